"""``python -m hjcp``: the ``hjcp`` command (``hjcp.pipeline.cli``)."""

from hjcp.pipeline.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
