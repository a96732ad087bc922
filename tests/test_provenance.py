"""What a stage's code digest covers (hjcp.provenance), on a package tree written by hand with a known answer.

The workflow reruns a stage when a module its digest covers changes, so a
module that the digest misses leaves stale results in place. The tree below
uses every import form a package with subpackages uses; the expected closure
of each entry is written out by hand.
"""

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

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
    shutil.copy(ROOT / "src/hjcp/provenance.py", package / "provenance.py")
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
