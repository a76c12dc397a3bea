"""The ``fconcepts`` command line.

Each command group lives in its own module (``cli_concepts``, ``cli_worlds``, ...), which offers
``register(subparsers)``; the parser sets ``func`` for the chosen command. Bad input raises
:class:`fconcepts.errors.InputError`, which is printed as one line and exits with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from fconcepts._version import __version__
from fconcepts.errors import InputError

# Command modules, registered in this order. A module that is absent is skipped, so that the
# command groups can land one by one.
_COMMAND_MODULES = (
    "fconcepts.cli_concepts",
    "fconcepts.cli_worlds",
    "fconcepts.cli_reproduce",
    "fconcepts.cli_compare",
    "fconcepts.cli_sensitivity",
    "fconcepts.cli_bench",
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every command group registered."""
    parser = argparse.ArgumentParser(
        prog="fconcepts",
        description="Hierarchical functional concepts for knowledge transfer among RL agents.",
    )
    parser.add_argument("--version", action="version", version=f"fconcepts {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the process exit code (0 success, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"fconcepts: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fconcepts: interrupted", file=sys.stderr)
        return 130
