"""The results page: one self-contained HTML file with every table and figure of a run, and where they came
from (the commit, the config and the machine that built it).

Figures are embedded as data URIs, so the page can be mailed or archived alone. Each figure and table
carries a ``data-kind`` attribute, and a small script marks every figure with the size it was drawn at, so
that a browser test can tell a page that shows everything from one with a broken image.
"""

from __future__ import annotations

import base64
import os
import platform
from pathlib import Path
from typing import Iterable

import jinja2
import pandas as pd
import yaml

from hjcp import __version__
from hjcp.core.files import atomic_write

_html = jinja2.Environment(loader=jinja2.PackageLoader("hjcp", "templates"), autoescape=True,
                           keep_trailing_newline=True)


def cpu_model() -> str:
    """The CPU model as /proc/cpuinfo names it (what labels a measurement here), else what Python knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def machine() -> dict:
    import torch

    return {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(),
            "torch": str(torch.__version__), "hjcp": __version__, "system": f"{platform.system()} {platform.release()}"}


def _title(path: Path, results: Path) -> str:
    return str(path.relative_to(results).with_suffix("")) if path.is_relative_to(results) else path.stem


def table_html(path: str | os.PathLike) -> str:
    frame = pd.read_csv(path)
    return frame.to_html(index=False, na_rep="-", border=0, classes="results", float_format=lambda v: f"{v:.4g}")


def figure_uri(path: str | os.PathLike) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def render(tables: Iterable[str | os.PathLike], figures: Iterable[str | os.PathLike], *, results: str | os.PathLike,
           config: dict, built_by: dict, code: str) -> str:
    """The page's HTML: ``tables`` (CSV files) and ``figures`` (PNG files), in the order given."""
    results = Path(results)
    tables = [{"title": _title(Path(p), results), "file": str(Path(p)), "html": table_html(p)} for p in tables]
    figures = [{"title": _title(Path(p), results), "file": str(Path(p)), "uri": figure_uri(p)} for p in figures]
    return _html.get_template("results.html.j2").render(
        tables=tables, figures=figures, commit=code, machine=built_by, results=str(results),
        config=yaml.safe_dump(config, sort_keys=True, default_flow_style=None, width=100))


def results_page_job(tables, figures, out_html, *, config: dict, code: str, built_by: dict | None = None):
    """Write the results page of a run to ``out_html``, in the run's results folder."""
    tables, figures = list(tables), list(figures)
    text = render(tables, figures, results=Path(out_html).parent, config=config, built_by=built_by or machine(),
                  code=code)
    atomic_write(out_html, lambda tmp: Path(tmp).write_text(text))
    print(f"{out_html}: {len(tables)} tables, {len(figures)} figures, {len(text) / 1e6:.1f} MB")
