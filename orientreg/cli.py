"""The ``orientreg`` command line."""

import argparse
import sys

from orientreg._version import __version__


def build_parser():
    """The argument parser of the ``orientreg`` command."""
    parser = argparse.ArgumentParser(
        prog="orientreg",
        description=(
            "Statistical modelling of orientation trajectories "
            "(Faraway & Choe, 2009): slerp residuals, Bezier control points "
            "and their regression on subject and task factors."
        ),
    )
    parser.add_argument("--version", action="version", version=f"orientreg {__version__}")
    parser.add_subparsers(dest="command", metavar="COMMAND")
    return parser


def main(argv=None):
    """Entry point of the ``orientreg`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return 0  # pragma: no cover - subcommands dispatch here


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
