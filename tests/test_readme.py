"""Every ```python block of README.md (and of docs/library.md, which it points to) runs as written: on its own,
top to bottom, in a fresh interpreter.

Blocks that need a finished workflow run (files under results/) are ```text or ```console blocks in
the README, or guard themselves, so each block here runs in an empty folder without results/.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCUMENTS = (README, ROOT / "docs" / "library.md")  # the README's examples, and those it points to
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks() -> list[tuple[str, str]]:
    """``(where, code)`` of every ```python block of ``DOCUMENTS``, ``where`` the file and line of its opening
    fence."""
    blocks = []
    for document in DOCUMENTS:
        text = document.read_text(encoding="utf-8")
        blocks += [(f"{document.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}", m.group(1))
                   for m in FENCE.finditer(text)]
    return blocks


BLOCKS = python_blocks()


def test_the_readme_has_python_blocks():
    assert BLOCKS, "README.md has no ```python block: the fence pattern no longer matches it"


@pytest.mark.slow  # each block starts an interpreter and imports torch; one trains a toy member
@pytest.mark.parametrize("line,code", BLOCKS, ids=[where for where, _ in BLOCKS])
def test_readme_block_runs(line, code, tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT / "src"), env.get("PYTHONPATH")]))
    # One torch thread, as every workflow job runs: two threads on a busy 2-core machine are many times slower.
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MKL_NUM_THREADS", "1")
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, (
        f"the block at {line} exited with {proc.returncode}\n"
        f"--- stderr ---\n{proc.stderr}\n--- stdout ---\n{proc.stdout}")
