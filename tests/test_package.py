import subprocess
import sys

import pytest


def test_every_public_name_resolves():
    import hjcp

    missing = [name for name in hjcp.__all__ if getattr(hjcp, name, None) is None]
    assert missing == []


@pytest.mark.parametrize("modules", [
    "hjcp",
    # what workflow/rules/common.smk imports: every job's process parses the Snakefile, so torch there would
    # cost every job its import time
    "hjcp.names, hjcp.evaluation, hjcp.provenance, hjcp.strategies, hjcp.systems, hjcp.ensemble_calibration, "
    "hjcp.config, hjcp.config_checks, hjcp.coverage, hjcp.subsets",
    # what the jobs outside hjcp.jobs.TORCH_RULES import (quantiles, summaries, tables, figures): a torch import
    # is 2 to 3 s of each such job, a fifth of the smoke run's jobs
    "hjcp.jobs, hjcp.conformal, hjcp.quality, hjcp.risk, hjcp.subsets, hjcp.tables, hjcp.figures, hjcp.coverage, "
    "hjcp.controller, hjcp.io",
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

    from hjcp.provenance import _imported_modules

    root = Path(__file__).resolve().parents[1] / "src"
    graph = {}
    for path in sorted((root / "hjcp").rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        imported = _imported_modules(ast.parse(path.read_text()), module)
        # A module's parent packages run before it; an edge to them is no circle of this module's making.
        graph[module] = {m for m in imported if m != module and not module.startswith(m + ".")}
    assert {"hjcp", "hjcp.systems", "hjcp.env"} <= set(graph)  # the walk found the package
    try:
        list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"import circle: {' -> '.join(exc.args[1])}")


def test_the_papers_alpha_is_defined_once():
    """PAPER_ALPHA is the code's; the schema's defaults and DDPGConfig's validation alpha must agree with it."""
    from pathlib import Path

    import yaml

    import hjcp
    from hjcp.ddpg import DDPGConfig
    from hjcp.paper_values import PAPER_ALPHA

    schema = yaml.safe_load((Path(hjcp.__file__).parent / "schemas/config.schema.yaml").read_text())["properties"]
    assert schema["tables"]["properties"]["alpha"]["default"] == PAPER_ALPHA
    assert schema["certify"]["properties"]["alpha"]["default"] == PAPER_ALPHA
    assert DDPGConfig().eval_alpha == PAPER_ALPHA


def test_help_lists_every_benchmark():
    from hjcp import bench
    from hjcp.__main__ import BENCH_COMMANDS

    assert list(BENCH_COMMANDS) == bench.commands()
