"""The ``hradviz`` command line: one module per subcommand, ``main(argv=None)`` for tests."""
from __future__ import annotations

import argparse
import sys
import warnings

from solver.errors import BudgetError, ConfigError, NonFiniteError, SceneError

from hradviz.errors import ResultError, SweepError, UsageError

from . import animate, batch, chart, demo, figure, prepare, render, serve, solve, view

SUBCOMMANDS = (solve, prepare, render, figure, animate, view, serve, demo, chart, batch)


#: Exit status after Ctrl-C (SIGINT): 128 + the signal's number, as shells report it.
INTERRUPTED = 130


def one_line(text):
    """``text`` on one line: newlines (a file name may hold them) written as ``\\n``."""
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``hradviz solve: error: ...``) and
    exit status 2, without the usage text argparse prints above them."""

    def error(self, message):
        print(f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)",
              file=sys.stderr)
        raise SystemExit(2)


def build_parser():
    """The argument parser with every subcommand registered."""
    parser = OneLineParser(
        prog="hradviz", description="Importance-driven hierarchical radiosity and its pictures.")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


class _Warnings:
    """Warnings as one line each on stderr, the repeats of a category counted instead of
    shown: a damaged file can raise thousands (one per line of it) of one kind."""

    def __init__(self, command):
        self.command, self.counts = command, {}

    def show(self, message, category, filename, lineno, file=None, line=None):
        seen = self.counts.get(category, 0)
        self.counts[category] = seen + 1
        if not seen:
            print(f"hradviz {self.command}: warning: {one_line(message)}", file=sys.stderr)

    def summary(self):
        for category, count in self.counts.items():
            if count > 1:
                print(f"hradviz {self.command}: warning: {count - 1} more "
                      f"{category.__name__} warnings like the one above", file=sys.stderr)


def main(argv=None):
    """Run one subcommand; returns the exit status (0 ok, 2 bad input or usage, 130 after
    Ctrl-C). Every error and warning is one line on stderr.

    Examples
    --------
    >>> main(["solve", "data/cornell.toml", "--out", "out/cornell"])  # doctest: +SKIP
    0
    """
    args = build_parser().parse_args(argv)
    shown = _Warnings(args.command)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = shown.show
            try:
                return args.run(args) or 0
            finally:
                shown.summary()
    except (SceneError, UsageError, ResultError, SweepError, NonFiniteError, BudgetError,
            ConfigError, OSError) as error:
        print(f"hradviz {args.command}: error: {one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # a progress bar may hold the line: the message starts one of its own
        start = "" if getattr(args, "quiet", False) else "\n"
        print(f"{start}hradviz {args.command}: interrupted; nothing more was written",
              file=sys.stderr)
        return INTERRUPTED
