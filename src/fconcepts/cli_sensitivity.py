"""``fconcepts sensitivity CASE|all``: the transfer gain under the method's choices.

Same protocol flags as ``reproduce`` (the base of every variant; default 100 runs per variant),
into ``results/sensitivity/<case>/sensitivity.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fconcepts.cli_protocol import ExperimentCommand
from fconcepts.experiments import PAPER_CONDITIONS, ProtocolConfig


def run_case(cfg: ProtocolConfig, args: argparse.Namespace, jobs: int):
    """Run every variant of one case and write its sensitivity table."""
    from fconcepts.sensitivity import run_variants, write_sensitivity

    out = Path(args.out)
    groups = tuple(args.groups.split(",")) if args.groups else None
    outcomes = run_variants(cfg, out, jobs=jobs, overwrite=args.overwrite, groups=groups,
                            backend=args.backend, address=args.address)
    path = out / cfg.spec.name / "sensitivity.md"
    write_sensitivity(outcomes, path)
    print(f"{cfg.spec.name}: {len(outcomes)} variants -> {path}", flush=True)
    return outcomes


def _extra(p: argparse.ArgumentParser) -> None:
    p.add_argument("--groups", default=None,
                   help="only these variant groups, comma-separated (thresholds, order, U0, K, "
                        "action_values, concept_uncertainty, transfer_tau, algorithm, "
                        "source_episodes, source_seed; base always runs)")


COMMAND = ExperimentCommand(
    "sensitivity", "how the transfer gain moves with the method's choices",
    __doc__.split("\n\n")[0], run_case,
    defaults={"conditions": PAPER_CONDITIONS, "runs": 100, "out": "results/sensitivity"},
    extra=_extra, resamples=500)  # run_variants' bootstrap resamples


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sensitivity`` command."""
    COMMAND.register(sub)
