"""``fconcepts sensitivity gridworld|taxi|all``: the transfer gain under the method's choices.

Same protocol flags as ``reproduce`` (the base of every variant; default 100 runs per variant),
into ``results/sensitivity/<case>/sensitivity.md``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from fconcepts.cli_reproduce import add_protocol_arguments, configs_from_args
from fconcepts.experiments import PAPER_CONDITIONS


def _run(args: argparse.Namespace) -> int:
    from fconcepts.sensitivity import run_variants, write_sensitivity

    jobs = args.jobs or os.cpu_count() or 1
    out = Path(args.out)
    groups = tuple(args.groups.split(",")) if args.groups else None
    for cfg in configs_from_args(args):
        outcomes = run_variants(cfg, out, jobs=jobs, overwrite=args.overwrite, groups=groups)
        path = out / cfg.case / "sensitivity.md"
        write_sensitivity(outcomes, path)
        print(f"{cfg.case}: {len(outcomes)} variants -> {path}", flush=True)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sensitivity`` command."""
    p = sub.add_parser("sensitivity", help="how the transfer gain moves with the method's "
                                           "choices", description=__doc__.split("\n\n")[0])
    add_protocol_arguments(p, PAPER_CONDITIONS)
    p.set_defaults(out="results/sensitivity", runs=100)
    p.add_argument("--groups", default=None,
                   help="only these variant groups, comma-separated (thresholds, order, U0, K, "
                        "action_values, concept_uncertainty, transfer_tau, algorithm, "
                        "source_episodes, source_seed; base always runs)")
    p.set_defaults(func=_run)
