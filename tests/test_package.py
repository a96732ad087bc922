import subprocess
import sys
from pathlib import Path

import pytest


def test_every_public_name_resolves():
    import hjcp

    missing = [name for name in hjcp.__all__ if getattr(hjcp, name, None) is None]
    assert missing == []


@pytest.mark.parametrize("modules", [
    "hjcp",
    # what workflow/rules/common.smk imports: every job's process parses the Snakefile, so torch there would
    # cost every job its import time
    "hjcp.pipeline.plan, hjcp.pipeline.rules, hjcp.core.layout, hjcp.report.figures, hjcp.evaluate.names, "
    "hjcp.evaluate.cells, hjcp.pipeline.provenance, hjcp.safety.strategies, hjcp.systems, hjcp.safety.modes, "
    "hjcp.pipeline.config, hjcp.pipeline.config_checks, hjcp.evaluate.coverage, hjcp.evaluate.subsets",
    # what the jobs that declare no torch import (quantiles, summaries, tables, figures): a torch import is 2 to
    # 3 s of each such job, a fifth of the smoke run's jobs
    "hjcp.pipeline.jobs, hjcp.pipeline.report_jobs, hjcp.core.conformal, hjcp.evaluate.quality, hjcp.evaluate.risk, hjcp.evaluate.subsets, hjcp.report.tables, hjcp.report.figures.cells, hjcp.report.figures.audits, hjcp.report.figures.members, hjcp.evaluate.coverage, "
    "hjcp.core.protocols, hjcp.artifacts",
])
def test_import_stays_free_of_torch(modules):
    code = f"import sys, {modules}; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_no_import_circle_in_the_package():
    """Modules import one another one way only, counting every import (a deferred one inside a function too)
    and a registry's ``"hjcp.module:Class"`` strings, as the code digests count them."""
    import ast
    import graphlib
    from pathlib import Path

    from hjcp.pipeline.provenance import _imported_modules

    root = Path(__file__).resolve().parents[1] / "src"
    graph = {}
    for path in sorted((root / "hjcp").rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        imported = _imported_modules(ast.parse(path.read_text()), module)
        # A module's parent packages run before it; an edge to them is no circle of this module's making.
        graph[module] = {m for m in imported if m != module and not module.startswith(m + ".")}
    assert {"hjcp", "hjcp.systems", "hjcp.systems.highway"} <= set(graph)  # the walk found the package
    try:
        list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"import circle: {' -> '.join(exc.args[1])}")


# The pipeline's stages, lowest first: a module imports its own subpackage and those below it, never one above.
# learn and safety share a rank and do not import each other: members meet filters only in evaluate and pipeline.
LAYERS = {"core": 0, "artifacts": 1, "systems": 2, "learn": 3, "safety": 3, "evaluate": 4, "report": 5,
          "pipeline": 6, "lab": 7}


def test_imports_run_down_the_pipeline_only():
    import ast
    from pathlib import Path

    from hjcp.pipeline.provenance import _imported_modules

    root = Path(__file__).resolve().parents[1] / "src"
    found, wrong = set(), []
    for path in sorted((root / "hjcp").rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        if len(parts) < 2 or parts[1] not in LAYERS:
            continue  # hjcp/__init__ (the lazy public surface) and hjcp/__main__ sit above every layer
        found.add(parts[1])
        for other in _imported_modules(ast.parse(path.read_text()), module):
            layer = other.split(".")[1] if "." in other else None
            if layer in LAYERS and layer != parts[1] and LAYERS[layer] >= LAYERS[parts[1]]:
                wrong.append(f"{module} imports {other}")
    assert found == set(LAYERS)
    assert wrong == []


def test_no_highway_default_outside_the_highway():
    """Every seam takes its system: only hjcp.systems.highway, and what studies the highway alone (the
    lab, the scene figure), builds a Highway()."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "src" / "hjcp"
    allowed = {"systems/highway", "lab"}
    builds = [str(p.relative_to(root)) for p in root.rglob("*.py") if "Highway(" in p.read_text()
              and not any(str(p.relative_to(root)).startswith(a) for a in allowed)]
    assert builds == []


def test_the_papers_alpha_is_defined_once():
    """PAPER_ALPHA is the code's; the schema's defaults and DDPGConfig's validation alpha must agree with it."""
    from pathlib import Path

    import yaml

    import hjcp
    from hjcp.learn.config import DDPGConfig
    from hjcp.core.paper import PAPER_ALPHA

    schema = yaml.safe_load((Path(hjcp.__file__).parent / "schemas/config.schema.yaml").read_text())["properties"]
    assert schema["tables"]["properties"]["alpha"]["default"] == PAPER_ALPHA
    assert schema["certify"]["properties"]["alpha"]["default"] == PAPER_ALPHA
    assert DDPGConfig().eval_alpha == PAPER_ALPHA


def test_help_lists_every_benchmark_and_probe():
    from hjcp.lab import bench, probes
    from hjcp.pipeline.cli import BENCH_COMMANDS, PROBE_COMMANDS

    assert list(BENCH_COMMANDS) == bench.commands()
    assert list(PROBE_COMMANDS) == probes.commands()


def test_one_version_in_the_package_its_metadata_the_citation_and_the_changelog():
    """A release moves all four together: hjcp.__version__ (which pyproject.toml reads), the installed
    metadata, CITATION.cff and the newest released heading of CHANGELOG.md."""
    import re
    from importlib.metadata import version

    import yaml

    import hjcp

    root = Path(__file__).resolve().parents[1]
    citation = yaml.safe_load((root / "CITATION.cff").read_text())
    released = re.findall(r"^## (\d+\.\d+\.\d+) \((\d{4}-\d{2}-\d{2})\)$", (root / "CHANGELOG.md").read_text(), re.M)
    assert released, "CHANGELOG.md names no release ('## X.Y.Z (YYYY-MM-DD)')"
    assert hjcp.__version__ == version("hjcp") == str(citation["version"]) == released[0][0]
    assert str(citation["date-released"]) == released[0][1]
