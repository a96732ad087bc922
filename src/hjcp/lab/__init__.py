"""Outside the workflow: performance benchmarks (``bench``) and research probes (``probes``, ``diagnostics``,
the Stable-Baselines3 race). They measure and print; no workflow stage depends on them."""

import argparse


def subcommands(parser: argparse.ArgumentParser) -> list[str]:
    """The subcommands of a lab parser, for ``hjcp --help``."""
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(action.choices)


def run_command(parser: argparse.ArgumentParser, argv=None) -> int:
    """Parse ``argv`` with a lab parser and run the subcommand it names: a bad argument or an unreadable file
    is one line and exit status 2 (``hjcp.pipeline.arguments``)."""
    from hjcp.pipeline.arguments import run

    return run(parser, argv)
