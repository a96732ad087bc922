"""The results page: one self-contained HTML file with a run's findings, its formatted tables and figures, links
to the raw tables, and where they came from (the commit, the config and the machine that built it).

It leads with the findings (``results/findings.md``, ``hjcp.report.findings``) and, where the config names a
reference run, the comparison with it (``results/comparison.md``); then each table as its Markdown file formats
it (rates with their intervals, three digits), each with a link to its CSV; then the figures.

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


def markdown_html(text: str, drop_title: bool = False) -> str:
    """A Markdown file of the run (findings, a formatted table) as HTML; ``drop_title`` leaves out a leading
    ``# heading`` (the page has its own)."""
    import markdown

    if drop_title and text.startswith("# "):  # and its sections one level down, under the page's own heading
        text = (text.split("\n", 1)[1] if "\n" in text else "").replace("\n## ", "\n### ")
    # Markdown passes raw HTML through: a "<" of the run's text (a controller's name, a cell) stays text.
    html = markdown.markdown(text.replace("<", "&lt;"), extensions=["tables"], output_format="html")
    return html.replace("<table>", '<table class="results">')


def figure_uri(path: str | os.PathLike) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


# Formatted tables longer than this many rows are folded (the exploratory subsets family has 156).
FOLD_ROWS = 40


def render(tables: Iterable[str | os.PathLike], figures: Iterable[str | os.PathLike], *, results: str | os.PathLike,
           config: dict, built_by: dict, code: str, reports: Iterable[str | os.PathLike] = (),
           markdown: Iterable[str | os.PathLike] = ()) -> str:
    """The page's HTML: ``reports`` (the findings, the comparison: Markdown), ``markdown`` (formatted tables),
    ``tables`` (CSV files, linked) and ``figures`` (PNG files), in the order given."""
    results = Path(results)

    def link(p):
        p = Path(p)
        return p.relative_to(results).as_posix() if p.is_relative_to(results) else p.as_posix()

    reports = [{"title": _title(Path(p), results), "file": str(Path(p)),
                "html": markdown_html(Path(p).read_text(), drop_title=True)} for p in reports]
    csvs = {Path(p).with_suffix("").as_posix(): p for p in tables}
    formatted = []
    for p in markdown:
        text = Path(p).read_text()
        raw = csvs.get(Path(p).with_suffix("").as_posix())
        formatted.append({"title": _title(Path(p), results), "file": str(Path(p)), "html": markdown_html(text),
                          "csv": link(raw) if raw else None, "fold": text.count("\n|") > FOLD_ROWS})
    tables = [{"title": _title(Path(p), results), "file": str(Path(p)), "href": link(p)} for p in tables]
    figures = [{"title": _title(Path(p), results), "file": str(Path(p)), "uri": figure_uri(p)} for p in figures]
    return _html.get_template("results.html.j2").render(
        reports=reports, formatted=formatted, tables=tables, figures=figures, commit=code, machine=built_by,
        results=str(results), config=yaml.safe_dump(config, sort_keys=True, default_flow_style=None, width=100))


def results_page_job(tables, figures, out_html, *, config: dict, code: str, built_by: dict | None = None,
                     reports=(), markdown=()):
    """Write the results page of a run to ``out_html``, in the run's results folder."""
    tables, figures, reports, markdown = list(tables), list(figures), list(reports), list(markdown)
    text = render(tables, figures, results=Path(out_html).parent, config=config, built_by=built_by or machine(),
                  code=code, reports=reports, markdown=markdown)
    atomic_write(out_html, lambda tmp: Path(tmp).write_text(text))
    print(f"{out_html}: {len(reports)} reports, {len(markdown)} formatted tables, {len(tables)} raw tables, "
          f"{len(figures)} figures, {len(text) / 1e6:.1f} MB")
