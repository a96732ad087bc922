"""The results page (hjcp.report.page): what it holds, byte for byte, and how a real browser draws it."""

import base64
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from conftest import SMOKE_RESULTS  # noqa: E402
from hjcp.report import browser, page  # noqa: E402


def _png(path: Path, height: int, width: int) -> None:
    image = np.zeros((height, width, 3))
    image[:, : width // 2, 0] = 1.0
    mpimg.imsave(path, image)


BUILT_BY = {"cpu": "Test CPU", "cores": 2, "python": "3.11", "torch": "2.13.0", "hjcp": "0", "system": "Linux"}


def test_the_page_leads_with_the_findings_then_formatted_tables_linking_their_csvs_then_figures(tmp_path):
    results = tmp_path / "results"
    (results / "tables").mkdir(parents=True)
    (results / "figures").mkdir()
    pd.DataFrame({"controller": ["member1", "nominal"], "violation_rate": [0.0123456, 0.515]}).to_csv(
        results / "tables/table1.csv", index=False)
    (results / "tables/table1.md").write_text("Table 1, ours.\n\n| controller | violation |\n|---|---|\n"
                                              "| member 1 | 0.012 [0.007, 0.021] |\n| pi_nom only | 0.515 |\n")
    (results / "findings.md").write_text("# Findings\n\n## Table 1\n\n- pi_nom alone violates in 0.515.\n")
    _png(results / "figures/a.png", 20, 30)
    _png(results / "figures/b.png", 7, 11)
    html = page.render([results / "tables/table1.csv"], [results / "figures/a.png", results / "figures/b.png"],
                       results=results, config={"seeds": [1, 2], "alphas": [0.06]}, code="abc123", built_by=BUILT_BY,
                       reports=[results / "findings.md"], markdown=[results / "tables/table1.md"])
    uris = re.findall(r'<img src="data:image/png;base64,([^"]+)"', html)
    assert [base64.b64decode(u) for u in uris] == [(results / f"figures/{n}.png").read_bytes() for n in "ab"]
    # the findings come first, as HTML, without their file's own title
    assert html.index('data-kind="report"') < html.index('data-kind="table"') < html.index('data-kind="figure"')
    assert "<li>pi_nom alone violates in 0.515.</li>" in html and "<h1>Findings</h1>" not in html
    # the table as its Markdown formats it (three digits, intervals), with a link to its raw CSV
    assert re.findall(r'data-kind="table" data-file="([^"]+)"', html) == [str(results / "tables/table1.md")]
    assert '<table class="results">' in html and "<td>0.012 [0.007, 0.021]</td>" in html
    assert '<a href="tables/table1.csv">raw CSV</a>' in html and "0.0123456" not in html
    assert re.findall(r'<a href="([^"]+)" data-file=', html) == ["tables/table1.csv"]
    assert "abc123" in html and "Test CPU, 2 cores" in html and "seeds:" in html


def test_markup_in_a_tables_text_is_escaped_not_run(tmp_path):
    (tmp_path / "t.md").write_text("| name |\n|---|\n| <script>alert(1)</script> |\n")
    html = page.render([], [], results=tmp_path, config={}, code="x", built_by=BUILT_BY, markdown=[tmp_path / "t.md"])
    assert "<script>alert(1)</script>" not in html and "&lt;script&gt;" in html


def _expected(r: Path):
    """What `all` builds for the smoke config: its tables and summaries (formatted, and raw), its findings, and
    every figure of figures/ but those of the targets outside `all` (the smoke run drives them too)."""
    outside = ("deployment", "draws", "adaptive")
    tables = sorted([*r.glob("tables/*.csv"), r / "eval/summary.csv", r / "certify/summary.csv",
                     r / "coverage/summary.csv"])
    tables = [t for t in tables if t.stem not in outside]
    formatted = [t.with_suffix(".md") for t in tables if t.with_suffix(".md").is_file()]
    figures = sorted(f for f in r.glob("figures/*.png") if f.stem not in outside)
    return tables, formatted, figures


def test_the_smoke_runs_page_lists_every_table_and_figure_of_all(smoke_run):
    r = smoke_run / SMOKE_RESULTS
    html = (r / "index.html").read_text()
    tables, formatted, figures = _expected(r)
    listed_raw = re.findall(r'<a href="([^"]+)" data-file=', html)
    listed_tables = re.findall(r'data-kind="table" data-file="([^"]+)"', html)
    listed_figures = re.findall(r'data-kind="figure" data-file="([^"]+)"', html)
    assert sorted(r / p for p in listed_raw) == tables
    assert sorted(smoke_run / p for p in listed_tables) == sorted(formatted)
    assert sorted(smoke_run / p for p in listed_figures) == figures
    assert listed_tables[:2] == [f"{SMOKE_RESULTS}/tables/table1.md", f"{SMOKE_RESULTS}/tables/table2.md"]
    assert re.findall(r'data-kind="report" data-file="([^"]+)"', html) == [f"{SMOKE_RESULTS}/findings.md"]


needs_browser = pytest.mark.skipif(browser.find_browser() is None, reason=(
    "no headless chromium here: `make test` installs Debian's where it runs as root with apt-get; "
    "test_the_smoke_runs_page_lists_every_table_and_figure_of_all checks the page's content without one"))


@needs_browser
def test_a_real_browser_draws_every_figure_at_its_size_and_every_table(smoke_run, tmp_path):
    r = smoke_run / SMOKE_RESULTS
    tables, formatted, figures = _expected(r)
    dom = browser.rendered_dom(r / "index.html")
    assert 'data-loaded="yes"' in dom  # the page's script ran to its end
    drawn = dict(re.findall(r'data-file="([^"]+)" data-drawn="(\d+x\d+)"', dom))
    assert len(drawn) == len(figures)
    for figure in figures:
        height, width = mpimg.imread(figure).shape[:2]
        assert drawn[str(figure.relative_to(smoke_run))] == f"{width}x{height}", figure
    sections = re.findall(r'<section id="table-\d+" data-kind="table" data-file="([^"]+)"[^>]*>(.*?)</section>', dom,
                          re.S)
    assert len(sections) == len(formatted)
    for file, section in sections:  # each Markdown table's header and every row, as the browser parsed them
        rows = [line for line in (smoke_run / file).read_text().splitlines()
                if line.startswith("|") and not line.startswith("|---")]
        empty = len(re.findall(r"<tr>\s*(?:<td></td>\s*)+</tr>", section))  # a table with no rows gets one blank
        assert section.count("<tr") - empty == len(rows), file

    shot = browser.screenshot(r / "index.html", tmp_path / "page.png")
    pixels = mpimg.imread(shot)[..., :3]
    assert pixels.shape[:2] == (2400, 1280)
    ink = (pixels < 0.9).any(axis=2).mean()  # share of pixels that are not white
    assert 0.01 < ink < 0.9, ink
