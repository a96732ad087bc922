"""A real headless browser on a results page: its DOM after the page's scripts ran, and a screenshot.

Chromium comes from the system (``make browser`` installs Debian's where it can); nothing here downloads
one. The flags keep it off the network, which this machine's closed network would refuse many times over.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
          "--disable-background-networking", "--disable-component-update", "--disable-sync", "--hide-scrollbars")


class BrowserError(RuntimeError):
    """No browser, or one that failed; the message says which and why."""


def find_browser() -> str | None:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def _run(page: str | os.PathLike, *args: str, timeout: float) -> subprocess.CompletedProcess:
    browser = find_browser()
    if browser is None:
        raise BrowserError(f"no headless browser found (looked for {', '.join(BROWSERS)}); `make browser` "
                           "installs Debian's chromium")
    with tempfile.TemporaryDirectory(prefix="hjcp-browser-") as profile:
        proc = subprocess.run([browser, *_FLAGS, f"--user-data-dir={profile}", *args, Path(page).resolve().as_uri()],
                              capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise BrowserError(f"{browser} exited with {proc.returncode}: {proc.stderr.strip()[-500:]}")
    return proc


def rendered_dom(page: str | os.PathLike, *, timeout: float = 120, budget_ms: int = 10_000) -> str:
    """The page's DOM once it has loaded and its scripts have run."""
    return _run(page, f"--virtual-time-budget={budget_ms}", "--dump-dom", timeout=timeout).stdout


def screenshot(page: str | os.PathLike, out_png: str | os.PathLike, *, width: int = 1280, height: int = 2400,
               timeout: float = 120) -> Path:
    """A PNG of the page's first ``width`` x ``height`` pixels as the browser drew them."""
    out_png = Path(out_png).resolve()
    _run(page, f"--window-size={width},{height}", "--virtual-time-budget=10000", f"--screenshot={out_png}",
         timeout=timeout)
    if not out_png.is_file():
        raise BrowserError(f"the browser wrote no screenshot at {out_png}")
    return out_png


def main(argv=None) -> int:
    """``python -m hjcp.report.browser PAGE PNG``: a screenshot of a results page (``make screenshot``)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m hjcp.report.browser", description=main.__doc__)
    parser.add_argument("page", help="the results page (results/index.html)")
    parser.add_argument("png", help="the screenshot to write")
    args = parser.parse_args(argv)
    try:
        out = screenshot(args.page, args.png)
    except (BrowserError, subprocess.TimeoutExpired) as exc:
        print(f"python -m hjcp.report.browser: {exc}", file=sys.stderr)
        return 2
    print(f"{out}: {out.stat().st_size:,} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
