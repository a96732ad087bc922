"""Outside the workflow: performance benchmarks (``bench``) and research probes (``probes``, ``diagnostics``,
the Stable-Baselines3 race). They measure and print; no workflow stage depends on them."""

import argparse


def subcommands(parser: argparse.ArgumentParser) -> list[str]:
    """The subcommands of a lab parser, for ``hjcp --help``."""
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(action.choices)

