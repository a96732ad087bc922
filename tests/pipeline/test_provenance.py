"""What a stage's code digest covers (hjcp.pipeline.provenance), on a package tree written by hand with a known answer.

The workflow reruns a stage when a module its digest covers changes, so a
module that the digest misses leaves stale results in place. The tree below
uses every import form a package with subpackages uses; the expected closure
of each entry is written out by hand.
"""

import ast
import dis
import importlib
import importlib.util
import inspect
import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import edited_digests, rule_entries

ROOT = Path(__file__).resolve().parents[2]

TREE = {
    "__init__.py": "",
    "core/__init__.py": "",
    "core/seeding.py": "def stream(name):\n    return name\n",
    "core/rollout.py": "def simulate():\n    return 1\n",
    "core/unused.py": "X = 1\n",
    # a subpackage whose __init__ re-exports: importing any of its modules runs it, and what it imports
    "report/__init__.py": "from .tables import table\n",
    "report/tables.py": "from hjcp.core.seeding import stream\n\ndef table():\n    return stream('t')\n",
    "report/figures.py": "from ..core import seeding\n\ndef figure():\n    return seeding.stream('f')\n",
    "learn/__init__.py": "",
    "learn/ddpg.py": "import hjcp.core.rollout\n\ndef train():\n    return hjcp.core.rollout.simulate()\n",
    "systems/__init__.py": "SYSTEMS = {'highway': 'hjcp.systems.highway.dynamics:Highway'}\n",
    "systems/highway/__init__.py": "",
    "systems/highway/dynamics.py": "class Highway:\n    pass\n",
    "pipeline/__init__.py": "",
    "pipeline/config.py": "KEYS = ()\n",
    "pipeline/jobs.py": textwrap.dedent("""\
        from hjcp.report import figures
        from . import config
        from .config import KEYS


        def train_job():
            from hjcp.learn.ddpg import train
            return train()


        def figure_job():
            return figures.figure()


        def system_job():
            from hjcp.systems import SYSTEMS
            return SYSTEMS
        """),
}
COMMON = {"hjcp", "hjcp.pipeline", "hjcp.pipeline.jobs", "hjcp.pipeline.config"}  # every jobs entry's imports
EXPECTED = {
    "hjcp.pipeline.jobs:train_job": COMMON | {
        "hjcp.learn", "hjcp.learn.ddpg", "hjcp.core", "hjcp.core.rollout",
        # `from hjcp.report import figures` runs report/__init__, which imports tables, which imports seeding
        "hjcp.report", "hjcp.report.figures", "hjcp.report.tables", "hjcp.core.seeding"},
    "hjcp.pipeline.jobs:system_job": COMMON | {
        "hjcp.systems", "hjcp.systems.highway", "hjcp.systems.highway.dynamics",  # through the registry's string
        "hjcp.report", "hjcp.report.figures", "hjcp.report.tables", "hjcp.core", "hjcp.core.seeding"},
    "hjcp.learn.ddpg": {"hjcp", "hjcp.learn", "hjcp.learn.ddpg", "hjcp.core", "hjcp.core.rollout"},
}


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("tree")
    package = root / "hjcp"
    for relative, text in TREE.items():
        (package / relative).parent.mkdir(parents=True, exist_ok=True)
        (package / relative).write_text(text)
    shutil.copy(ROOT / "src/hjcp/pipeline/provenance.py", package / "provenance.py")
    return root


def _ask(root: Path, code: str):
    """Run ``code`` against the tree in a fresh interpreter (the digests are cached per process)."""
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                          env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _reached(root: Path) -> dict:
    entries = json.dumps(sorted(EXPECTED))
    return _ask(root, "import json; from hjcp.provenance import reached_modules; "
                      f"print(json.dumps({{e: reached_modules(e) for e in {entries}}}))")


def _digests(root: Path) -> dict:
    entries = json.dumps(sorted(EXPECTED))
    return _ask(root, "import json; from hjcp.provenance import code_digest; "
                      f"print(json.dumps({{e: code_digest(e) for e in {entries}}}))")


def test_every_import_form_is_followed(tree):
    reached = _reached(tree)
    for entry, expected in EXPECTED.items():
        assert set(reached[entry]) == expected, entry


def test_an_edit_changes_exactly_the_digests_that_reach_it(tree, tmp_path):
    before = _digests(tree)
    for relative in TREE:
        module = "hjcp." + relative.removesuffix(".py").removesuffix("/__init__").replace("/", ".")
        module = "hjcp" if module == "hjcp.__init__" else module
        edited = tmp_path / relative.replace("/", "_")
        shutil.copytree(tree, edited)
        path = edited / "hjcp" / relative
        # An import: a function entry covers its module's imports as well as the definitions it uses.
        path.write_text(path.read_text() + "\nimport os\n")
        after = _digests(edited)
        changed = {e for e in EXPECTED if after[e] != before[e]}
        assert changed == {e for e, modules in EXPECTED.items() if module in modules}, module


# -- the real package ---------------------------------------------------------------------------------------

def test_every_rule_s_code_parameter_names_what_its_script_calls():
    """The digest covers the entry a rule names, so the entry must be what the rule's script calls."""
    for rule, (entry, script) in rule_entries().items():
        module, _, function = entry.partition(":")
        tree = ast.parse((ROOT / "workflow/scripts" / script).read_text())
        imported = {a.asname or a.name: node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                    for a in node.names}
        called = {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
        jobs = {name for name in called if imported.get(name, "").startswith("hjcp.") and name not in ("job", "stem")}
        assert {f"{imported[name]}:{name}" for name in jobs} == {entry}, rule


def _code_objects(obj):
    """The code of a function, or of every method of a class, with the code nested in it."""
    members = [obj] if inspect.isfunction(obj) else [m for m in vars(obj).values() if inspect.isfunction(m)] \
        if inspect.isclass(obj) else []
    todo = [m.__code__ for m in members]
    while todo:
        code = todo.pop()
        yield code
        todo += [c for c in code.co_consts if inspect.iscode(c)]


def _runtime_reach(entry: str) -> set[str]:
    """The hjcp modules an entry can run, read from live objects and their bytecode rather than from the source:
    the entry function and the functions of its module that it names, its module's imports, and, whole, every
    module that any of them imports (at the top or inside a function), with the packages above each."""
    module, _, function = entry.partition(":")
    home = importlib.import_module(module)
    whole, todo = set(), []

    def reach(name: str) -> None:
        parts = name.split(".")
        for k in range(1, len(parts) + 1):
            prefix = ".".join(parts[:k])
            if prefix.startswith("hjcp") and prefix not in whole:
                whole.add(prefix)
                todo.append(importlib.import_module(prefix))

    def reach_object(obj) -> None:
        if inspect.ismodule(obj):
            reach(obj.__name__)
        elif (getattr(obj, "__module__", None) or "").startswith("hjcp"):
            reach(obj.__module__)

    def follow_imports(code) -> None:
        last = None
        for ins in dis.get_instructions(code):
            if ins.opname == "IMPORT_NAME" and ins.argval.startswith("hjcp"):
                last = importlib.import_module(ins.argval)
                reach(ins.argval)
            elif ins.opname == "IMPORT_FROM" and last is not None:
                sub = f"{last.__name__}.{ins.argval}"
                if importlib.util.find_spec(sub) is not None if hasattr(last, "__path__") else False:
                    reach(sub)  # a submodule, imported by this very statement
                else:
                    reach_object(getattr(last, ins.argval))

    for value in vars(home).values():  # the module's imports (top-level names from other modules)
        if inspect.ismodule(value) or getattr(value, "__module__", module) != module:
            reach_object(value)
    local, done = [getattr(home, function)], set()
    while local:  # the entry and the functions of its own module that it names
        obj = local.pop()
        if id(obj) in done:
            continue
        done.add(id(obj))
        for code in _code_objects(obj):
            follow_imports(code)
            for name in code.co_names:
                value = vars(home).get(name)
                if getattr(value, "__module__", None) == module and (inspect.isfunction(value) or
                                                                      inspect.isclass(value)):
                    local.append(value)
                elif value is not None:
                    reach_object(value)
    reach(module.rpartition(".")[0])  # its packages run when it is imported
    while todo:  # whole modules: everything they import, anywhere in them
        mod = todo.pop()
        if mod.__name__ == "hjcp":
            continue  # its names load lazily, on first use: importing it imports nothing else
        for value in vars(mod).values():
            if inspect.ismodule(value) and value.__name__.startswith(mod.__name__ + "."):
                continue  # a package's submodule, set on it by whoever imported the submodule
            reach_object(value)
            if getattr(value, "__module__", None) == mod.__name__:
                for code in _code_objects(value):
                    follow_imports(code)
    return whole | {module}


def test_each_library_edit_reruns_exactly_the_rules_whose_code_can_run_it(tmp_path):
    """For every module of src/hjcp in turn, an edit in a copy of the package changes the code parameter of
    exactly the rules whose digest covers the module, and of every rule whose code the bytecode walk above
    finds can run it (an independent reading of the same question, through live objects)."""
    entries = {e for e, _ in rule_entries().values()}
    modules = sorted(".".join(p.relative_to(ROOT / "src").with_suffix("").parts).removesuffix(".__init__")
                     for p in (ROOT / "src/hjcp").rglob("*.py"))
    out = edited_digests(tmp_path, entries, {m: (m, None, "\n_EDITED_FOR_THE_TEST = 1\n") for m in modules})
    out["changed"] = {m: sorted(e for e in entries if out[m][e] != out["before"][e]) for m in modules}
    assert len(out["changed"]) == len(modules) > 40
    # A module-level statement is part of the closure only where the whole module is reached: an entry whose
    # digest names a module but only some functions of it need not change, so compare against whole modules.
    for module, changed in out["changed"].items():
        covering = {e for e, reached in out["reached"].items() if module in reached}
        assert set(changed) <= covering, module
    for entry in entries:
        runtime = _runtime_reach(entry)
        digest = set(out["reached"][entry])
        assert runtime <= digest, f"{entry}: the digest misses {sorted(runtime - digest)}"
        for module in runtime - {entry.partition(':')[0]}:
            assert entry in out["changed"][module], f"an edit of {module} does not rerun {entry}"
