"""The ``hradviz`` command line: one module per subcommand, ``main(argv=None)`` for tests."""
from __future__ import annotations

import argparse
import sys

from solver.errors import BudgetError, NonFiniteError, SceneError

from hradviz.errors import ResultError, SweepError, UsageError

from . import animate, batch, chart, demo, figure, prepare, render, serve, solve, view

SUBCOMMANDS = (solve, prepare, render, figure, animate, view, serve, demo, chart, batch)


def build_parser():
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="hradviz", description="Importance-driven hierarchical radiosity and its pictures.")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def main(argv=None):
    """Run one subcommand; returns the exit status (0 ok, 2 bad input or usage).

    Examples
    --------
    >>> main(["solve", "data/cornell.toml", "--out", "out/cornell"])  # doctest: +SKIP
    0
    """
    args = build_parser().parse_args(argv)
    try:
        return args.run(args) or 0
    except (SceneError, UsageError, ResultError, SweepError, NonFiniteError, BudgetError,
            OSError) as error:
        print(f"hradviz {args.command}: error: {error}", file=sys.stderr)
        return 2
