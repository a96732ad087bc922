"""What a workflow stage's outputs depend on: the library code it runs, and which config keys are parameters.

Snakemake reruns a job when its rule's script or parameters change, but it does
not see the library the script imports. Each rule therefore carries
``code_digest(entry)`` as a parameter: a hash of the code its entry point can
reach inside ``hjcp``, read statically from the source (no torch import). The
hash is taken over the syntax tree with docstrings dropped, so comments,
formatting and documentation do not rerun anything, while any change to what
the code does reruns exactly the stages that run it, and what depends on them.
"""

from __future__ import annotations

import ast
import copy
import functools
import hashlib
import importlib.util
import os
from pathlib import Path

PACKAGE = "hjcp"

# Config keys that only change what is logged, never an output's numbers. Changing one
# must not rerun a stage, so the rules leave them out of their parameters.
LOGGING_ONLY = {"train": ("log_every",)}


def tracked(section: str, values: dict) -> dict:
    """``values`` of a config section without its logging-only keys, sorted so that key order is no change."""
    skip = LOGGING_ONLY.get(section, ())
    return {k: values[k] for k in sorted(values) if k not in skip}


def logging_only(section: str, values: dict) -> dict:
    """The logging-only keys of a config section that ``values`` sets."""
    return {k: values[k] for k in LOGGING_ONLY.get(section, ()) if k in values}


@functools.cache
def _package_root() -> Path:
    spec = importlib.util.find_spec(PACKAGE)  # a top-level name: found without running the package
    return Path(spec.origin).parent


@functools.cache
def _module_file(module: str) -> Path | None:
    """The source file of ``hjcp`` module or subpackage ``module``, found on disk without importing anything
    (``importlib.util.find_spec`` of a submodule would run its parent packages, and with them torch)."""
    parts = module.split(".")
    if parts[0] != PACKAGE or not all(part.isidentifier() for part in parts):
        return None
    base = _package_root().joinpath(*parts[1:])
    for candidate in (base / "__init__.py", base.with_suffix(".py")) if len(parts) > 1 else (base / "__init__.py",):
        if candidate.is_file():
            return candidate
    return None


def _parents(module: str) -> set[str]:
    """The packages above ``module`` inside ``hjcp``: importing it runs each of their ``__init__``."""
    parts = module.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts))}


@functools.cache
def _module_tree(module: str) -> tuple[Path, ast.Module]:
    path = _module_file(module)
    if path is None:
        raise ValueError(f"code_digest: no module {module!r}")
    return path, ast.parse(path.read_text(), filename=str(path))


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return tree


def _named_module(text: str) -> str | None:
    """The module of a registry string such as ``"hjcp.systems.highway:Highway"``, where that module exists."""
    module, colon, name = text.partition(":")
    if not (colon and name.isidentifier() and module.startswith(PACKAGE + ".")):
        return None
    return module if _module_file(module) else None


def _imported_modules(node: ast.AST, current: str) -> set[str]:
    """The ``hjcp`` modules that the imports anywhere inside ``node`` name, and those its strings name.

    Every import form counts: ``import hjcp.a.b``, ``from hjcp.a import b`` (a module where ``b`` is one, else a
    name in ``hjcp.a``), ``from hjcp.a.b import f`` and their relative forms (``from . import b``,
    ``from ..a import f``), with the packages above each module, whose ``__init__`` the import runs. A registry
    that maps names to ``"hjcp.module:Class"`` strings (``hjcp.systems.SYSTEMS``) reaches that code through
    ``importlib`` at run time, which no import statement shows; the string is the dependency.
    """
    source = _module_file(current)
    package = current if source is not None and source.name == "__init__.py" else current.rpartition(".")[0]
    found = set()
    for sub in ast.walk(node):
        if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
            named = _named_module(sub.value)
            if named:
                found.add(named)
        elif isinstance(sub, ast.Import):
            found |= {a.name for a in sub.names}
        elif isinstance(sub, ast.ImportFrom):
            base = sub.module or ""
            if sub.level:
                anchor = package.rsplit(".", sub.level - 1)[0] if sub.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            found.add(base)
            found |= {f"{base}.{a.name}" for a in sub.names if _module_file(f"{base}.{a.name}")}
    found = {m for m in found if _module_file(m)}
    return found.union(*(_parents(m) for m in found))


def _top_level_names(tree: ast.Module) -> dict[str, ast.stmt]:
    names = {}
    for stmt in tree.body:
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names[stmt.name] = stmt
        elif isinstance(stmt, (ast.Assign, ast.AnnAssign)):
            for target in stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]:
                for name in ast.walk(target):
                    if isinstance(name, ast.Name):
                        names[name.id] = stmt
    return names


def _function_closure(module: str, functions: set[str]) -> list[ast.stmt]:
    """The functions' definitions, the module-level definitions they reach by name, and the module's imports."""
    _, tree = _module_tree(module)
    definitions = _top_level_names(tree)
    missing = sorted(functions - set(definitions))
    if missing:
        raise ValueError(f"code_digest: {module} has no top-level {missing}")
    chosen, todo = {}, sorted(functions)
    while todo:
        name = todo.pop()
        stmt = definitions.get(name)
        if stmt is None or id(stmt) in chosen:
            continue
        chosen[id(stmt)] = stmt
        todo += [n.id for n in ast.walk(stmt) if isinstance(n, ast.Name)]
    imports = [s for s in tree.body if isinstance(s, (ast.Import, ast.ImportFrom))]
    return imports + [s for s in tree.body if id(s) in chosen]


@functools.cache
def _reached_part(name: str, functions: frozenset[str] | None) -> tuple[tuple[ast.stmt, ...], str, frozenset[str]]:
    """One module's reached statements (all of them where ``functions`` is None), their dump, and what they import.

    Cached because a Snakefile asks for some thirty digests whose closures share most modules: each module is
    copied, stripped and dumped once per process instead of once per rule.
    """
    body = _module_tree(name)[1].body if functions is None else _function_closure(name, set(functions))
    stmts = tuple(_strip_docstrings(ast.Module(body=copy.deepcopy(body), type_ignores=[])).body)
    imported = frozenset().union(*(_imported_modules(stmt, name) for stmt in stmts))
    return stmts, "\n".join(ast.dump(s) for s in stmts), imported


def _closure(entries: tuple[str, ...]) -> dict[str, tuple[ast.stmt, ...]]:
    """Module name -> the statements of it that ``entries`` can reach (docstrings dropped)."""
    return {name: part[0] for name, part in _reached_parts(entries).items()}


def _reached_parts(entries: tuple[str, ...]) -> dict[str, tuple[tuple[ast.stmt, ...], str, frozenset[str]]]:
    functions: dict[str, set[str]] = {}
    whole = set()
    for entry in entries:
        module, _, function = entry.partition(":")
        if function:
            functions.setdefault(module, set()).add(function)
        else:
            whole.add(module)
    reached = {}
    # Importing an entry's module runs the packages above it too.
    todo = [*functions, *whole, PACKAGE, *sorted(set().union(*(_parents(m) for m in [*functions, *whole])))]
    while todo:
        name = todo.pop()
        if name in reached:
            continue
        partial = name in functions and name not in whole
        reached[name] = _reached_part(name, frozenset(functions[name]) if partial else None)
        todo += sorted(reached[name][2] - set(reached))
    return reached


@functools.cache
def code_digest(*entries: str) -> str:
    """A hash of the ``hjcp`` code reachable from ``entries``: ``"hjcp.pipeline.train_member"``,
    ``"hjcp.pipeline.jobs:calibrate_job"``.

    A module entry covers the whole module; a ``module:function`` entry covers
    that function and the module-level definitions it uses. Both follow every
    ``hjcp`` import they contain, transitively, whole modules from there on,
    and always include the package's ``__init__`` (its version goes into
    checkpoints).
    """
    digest = hashlib.sha256()
    for name, (_, dumped, _) in sorted(_reached_parts(entries).items()):
        digest.update(name.encode() + b"\0" + dumped.encode() + b"\0")
    return digest.hexdigest()[:16]


def reached_modules(*entries: str) -> list[str]:
    """The modules that ``code_digest(*entries)`` covers (for reading and testing what a stage depends on)."""
    return sorted(_closure(entries))


def commit(root: str | os.PathLike) -> str:
    """The checkout's commit, with ``+changes`` where its tracked files differ from it; ``unknown`` outside git."""
    import subprocess

    def git(*args) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, check=True).stdout

    try:
        head = git("rev-parse", "--short=12", "HEAD").strip()
        changed = git("status", "--porcelain", "--untracked-files=no").strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+changes" if changed else "")
