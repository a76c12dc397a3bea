"""The ``fconcepts`` command line.

Each command group lives in its own module (``cli_concepts``, ``cli_worlds``, ...), which offers
``register(subparsers)``; the parser sets ``func`` for the chosen command. Bad input raises
:class:`fconcepts.errors.InputError`, which is printed as one line and exits with code 2.

Exit codes: 0 success; 2 bad input (an ``InputError``, an argparse error, a file that cannot
be read or written, a learner whose Q became NaN or infinite, or memory running out), always
one line ``fconcepts: error: ...`` and no traceback (``-v`` logs the traceback too); 130
interrupted by Ctrl-C and 143 by SIGTERM, the finished runs being kept for resuming.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from fconcepts._version import __version__
from fconcepts.errors import InputError, require
from fconcepts.runner import Terminated

# Command modules, registered in this order. A module that is absent is skipped, so that the
# command groups can land one by one.
_COMMAND_MODULES = (
    "fconcepts.cli_concepts",
    "fconcepts.cli_worlds",
    "fconcepts.cli_reproduce",
    "fconcepts.cli_compare",
    "fconcepts.cli_sensitivity",
    "fconcepts.cli_bench",
    "fconcepts.cli_sweep",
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
        return _fail(str(exc))
    except FloatingPointError as exc:  # the learner's check: Q became NaN or infinite
        return _fail(str(exc), args.verbose)
    except OSError as exc:  # a file or folder that cannot be read or written
        return _fail(_os_message(exc), args.verbose)
    except MemoryError:  # what the size checks could not foresee
        return _fail("out of memory: this command needs more memory than the machine has; "
                     "give it smaller sizes (fewer --runs or --episodes, say)", args.verbose)
    except KeyboardInterrupt:
        print(f"fconcepts: interrupted{_RESUME}", file=sys.stderr)
        return 130
    except Terminated:
        print(f"fconcepts: terminated (SIGTERM){_RESUME}", file=sys.stderr)
        return 143


def parse_list(text: str, flag: str, item: type = float) -> tuple:
    """A comma-separated flag value (``0.3,0.5,0.7``) as a tuple of ``item`` (every command's
    list flags, thresholds among them, read through this one parser)."""
    parts = [t.strip() for t in text.split(",") if t.strip()]
    if item is not float:
        return tuple(parts)
    try:
        return tuple(float(t) for t in parts)
    except ValueError:
        raise InputError(f"{flag} must be comma-separated numbers such as 0.3,0.5,0.7, got "
                         f"{text!r}") from None


def parse_assignments(items: Sequence[str], flag: str = "--option") -> dict[str, str]:
    """``NAME=VALUE`` items (every command's ``--option``) as a dict; names in snake case."""
    out = {}
    for item in items:
        name, eq, value = item.partition("=")
        name = name.strip().replace("-", "_")
        require(bool(eq and name), f"{flag} takes NAME=VALUE, got {item!r}")
        out[name] = value
    return out


def unknown_case(name: str, all_too: bool = False) -> str | None:
    """Why ``name`` names no case (None when it may: a known name, ``module:name``, which is
    checked when it is loaded, or with ``all_too`` "all"), in argparse's words for a bad
    choice."""
    from fconcepts import cases

    if ":" in name or name in cases.names() or (all_too and name == "all"):
        return None
    known = ", ".join([*cases.names(), *(["all"] if all_too else [])])
    return f"invalid choice: {name!r} (choose from {known}, or your own case as module:name)"


_RESUME = "; finished runs are saved, the same command resumes"


def _fail(message: str, traceback: bool = False) -> int:
    """Print ``fconcepts: error: message`` (one line) and return exit code 2."""
    if traceback:
        logging.getLogger("fconcepts").exception("details")
    print(f"fconcepts: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def _os_message(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}; check the path and its permissions"
