"""``fconcepts reproduce gridworld|taxi|all``: the paper's protocol, with its tables and figures.

Defaults are the paper's full protocol: 500 runs of 500 episodes per condition, the paper's
learning parameters and thresholds. Runs are spread over ``--jobs`` processes (default: all
cores); results land in ``--out``/<case>/ and an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from fconcepts.errors import require
from fconcepts.experiments import CASES, PAPER_CONDITIONS, ProtocolConfig
from fconcepts.learning import LearnerConfig


def _positive_int(name: str):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} must be at least 1, got {v}")
        return v
    return parse


def _thresholds(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"thresholds must be comma-separated numbers like 0.3,0.5,0.7, got {text!r}") from None


def _float(name: str):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not np.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return v
    return parse


def _names(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


_LEARNER_FLAGS = {  # flag -> (LearnerConfig field, help)
    "--alpha": ("alpha", "learning rate in (0, 1] (paper 0.1)"),
    "--gamma": ("gamma", "discount factor in [0, 1] (paper 0.9)"),
    "--K": ("K", "visit scale of U = var / (K C + 1) (default 1)"),
    "--U0": ("U0", "uncertainty before two targets (default 1000)"),
    "--tau-scale": ("tau_scale", "temperature tau = scale exp(-decay n) + min (default 1)"),
    "--tau-decay": ("tau_decay", "(default 1)"),
    "--tau-min": ("tau_min", "(default 1)"),
}


def learner_from_args(args: argparse.Namespace) -> LearnerConfig:
    """The learner configuration the flags ask for (defaults: the paper's)."""
    kw = {field: getattr(args, field) for field, _ in _LEARNER_FLAGS.values()
          if getattr(args, field) is not None}
    if args.tau_unit:
        kw["tau_unit"] = args.tau_unit
    if args.max_steps:
        kw["max_steps"] = args.max_steps
    return LearnerConfig(**kw)


def add_protocol_arguments(p: argparse.ArgumentParser, conditions: tuple[str, ...]) -> None:
    """The flags shared by ``reproduce`` and ``compare``."""
    p.add_argument("case", nargs="?", choices=(*CASES, "all"), help="which case study")
    p.add_argument("--runs", type=_positive_int("--runs"), default=500,
                   help="independent runs per condition (default 500)")
    p.add_argument("--episodes", type=_positive_int("--episodes"), default=500,
                   help="episodes per run (default 500)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--jobs", type=_positive_int("--jobs"), default=None,
                   help="processes (default: all cores)")
    p.add_argument("--out", default="results", help="output folder (default results)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace results of other parameters in the output folder")
    p.add_argument("--from", dest="from_config", metavar="CONFIG",
                   help="rerun the protocol saved in a config.json")
    p.add_argument("--conditions", type=_names, default=conditions,
                   help=f"comma-separated conditions (default {','.join(conditions)})")
    p.add_argument("--source-episodes", type=_positive_int("--source-episodes"), default=None,
                   help="episodes the source learns (default: the case's)")
    p.add_argument("--source-seed", type=int, default=None,
                   help="a separate seed for the source (default: spawned from --seed), so "
                        "that several sources meet the same paired target runs")
    p.add_argument("--concepts", metavar="H.json", default=None,
                   help="use this concept file instead of clustering the source")
    p.add_argument("--thresholds", type=_thresholds, default=None,
                   help="BSAS thresholds, comma-separated (default: the paper's)")
    p.add_argument("--order", choices=("given", "shuffle"), default="given")
    p.add_argument("--algorithm", choices=("bsas", "mbsas"), default="bsas")
    p.add_argument("--action-values", choices=("inherit", "centre"), default="inherit")
    p.add_argument("--concept-uncertainty", choices=("spread", "spread+centre"),
                   default="spread")
    p.add_argument("--transfer-tau", type=_float("--transfer-tau"), default=None,
                   help="a separate temperature for advised choices")
    for flag, (field, text) in _LEARNER_FLAGS.items():
        p.add_argument(flag, dest=field, type=_float(flag), default=None, help=text)
    p.add_argument("--tau-unit", choices=("episode", "step"), default=None,
                   help="what the temperature's n counts (default episode)")
    p.add_argument("--max-steps", type=_positive_int("--max-steps"), default=None,
                   help="episode step cap (default 1000)")
    p.add_argument("--noise", type=_float("--noise"), default=None,
                   help="action noise (default: grid world 0, taxi 0.1)")
    p.add_argument("--rewards", choices=("paper", "gymnasium"), default="paper",
                   help="taxi reward preset")
    p.add_argument("--map", default=None, help="grid-world map file")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def configs_from_args(args: argparse.Namespace) -> list[ProtocolConfig]:
    """One protocol per case the flags name (or the one saved in ``--from``)."""
    if args.from_config:
        from fconcepts.reproduce import load_config

        return [load_config(Path(args.from_config))]
    require(args.case is not None, "name a case (gridworld, taxi or all) or pass --from")
    cases = CASES if args.case == "all" else (args.case,)
    require(args.thresholds is None or len(cases) == 1,
            "--thresholds needs a single case, not 'all'")
    require(args.concepts is None or len(cases) == 1, "--concepts needs a single case, not 'all'")
    out = []
    for case in cases:
        kw = dict(case=case, runs=args.runs, episodes=args.episodes, seed=args.seed,
                  source_episodes=args.source_episodes or 0,
                  thresholds=args.thresholds or (), order=args.order, algorithm=args.algorithm,
                  action_values=args.action_values,
                  concept_uncertainty=args.concept_uncertainty,
                  transfer_tau=args.transfer_tau, learner=learner_from_args(args),
                  conditions=args.conditions, noise=args.noise, concepts=args.concepts,
                  source_seed=args.source_seed)
        if case == "gridworld":
            kw["map"] = args.map
        else:
            kw["rewards"] = args.rewards
        out.append(ProtocolConfig(**kw))
    return out


def _run(args: argparse.Namespace) -> int:
    from fconcepts.reproduce import run_case

    jobs = args.jobs or os.cpu_count() or 1
    out = Path(args.out)
    for cfg in configs_from_args(args):
        res = run_case(cfg, out, jobs=jobs, overwrite=args.overwrite,
                       figures=not args.no_figures)
        print(f"{cfg.case}: {cfg.runs} runs x {cfg.episodes} episodes in {res.seconds:.1f} s "
              f"-> {res.folder / 'report.md'}", flush=True)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``reproduce`` command."""
    p = sub.add_parser("reproduce", help="run the paper's protocol and write its report",
                       description=__doc__.split("\n\n")[0])
    add_protocol_arguments(p, PAPER_CONDITIONS)
    p.set_defaults(func=_run)
