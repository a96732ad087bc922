"""Atomic file writing and the small JSON/CSV formats the workflow exchanges (no torch needed)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def atomic_write(path: str | os.PathLike, write) -> None:
    """Call ``write(tmp_path)`` then rename onto ``path``, so no reader ever sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: str | os.PathLike, record: dict) -> None:
    text = json.dumps(record, indent=2, sort_keys=True) + "\n"
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def write_csv(path: str | os.PathLike, frame) -> None:
    atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False, float_format="%.10g"))


def read_quantile(path: str | os.PathLike) -> float:
    """q_hat from a per-alpha quantile file (``"inf"`` reads as ``float('inf')``)."""
    path = Path(path)
    try:
        record = json.loads(path.read_text())
        return float(record["q_hat"])
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such quantile file") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a quantile file ({exc})") from exc
