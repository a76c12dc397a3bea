"""``fconcepts reproduce CASE|all``: the paper's protocol, with its tables and figures.

Defaults are the paper's full protocol: 500 runs of 500 episodes per condition, the paper's
learning parameters and thresholds. Runs are spread over ``--jobs`` processes (default: all
cores); results land in ``--out``/<case>/ and an interrupted run resumes where it stopped.
The flags are those of every experiment command (:mod:`fconcepts.cli_protocol`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fconcepts.cli_protocol import ExperimentCommand
from fconcepts.experiments import PAPER_CONDITIONS, ProtocolConfig


def run_case(cfg: ProtocolConfig, args: argparse.Namespace, jobs: int):
    """Run one case's protocol into ``--out`` and say where its report is."""
    from fconcepts.reproduce import run_case as run

    res = run(cfg, Path(args.out), jobs=jobs, overwrite=args.overwrite,
              figures=not args.no_figures)
    print(f"{res.config.spec.name}: {cfg.runs} runs x {cfg.episodes} episodes in "
          f"{res.seconds:.1f} s -> {res.folder / 'report.md'}", flush=True)
    return res


COMMAND = ExperimentCommand(
    "reproduce", "run the paper's protocol and write its report", __doc__.split("\n\n")[0],
    run_case, defaults={"conditions": PAPER_CONDITIONS})


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``reproduce`` command."""
    COMMAND.register(sub)
