"""``fconcepts reproduce gridworld|taxi|all``: the paper's protocol, with its tables and figures.

Defaults are the paper's full protocol: 500 runs of 500 episodes per condition, the paper's
learning parameters and thresholds. Runs are spread over ``--jobs`` processes (default: all
cores); results land in ``--out``/<case>/ and an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from fconcepts.errors import require
from fconcepts.experiments import CASES, ProtocolConfig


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


def _configs(args: argparse.Namespace) -> list[ProtocolConfig]:
    if args.from_config:
        from fconcepts.reproduce import load_config

        return [load_config(Path(args.from_config))]
    require(args.case is not None, "name a case (gridworld, taxi or all) or pass --from")
    cases = CASES if args.case == "all" else (args.case,)
    require(args.thresholds is None or len(cases) == 1,
            "--thresholds needs a single case, not 'all'")
    out = []
    for case in cases:
        kw = dict(case=case, runs=args.runs, episodes=args.episodes, seed=args.seed,
                  source_episodes=args.source_episodes or 0,
                  thresholds=args.thresholds or (), order=args.order, algorithm=args.algorithm,
                  action_values=args.action_values, transfer_tau=args.transfer_tau)
        if case == "gridworld":
            kw["map"] = args.map
        out.append(ProtocolConfig(**kw))
    return out


def _run(args: argparse.Namespace) -> int:
    from fconcepts.reproduce import run_case

    jobs = args.jobs or os.cpu_count() or 1
    configs = _configs(args)
    out = Path(args.out)
    for cfg in configs:
        res = run_case(cfg, out, jobs=jobs, overwrite=args.overwrite,
                       figures=not args.no_figures)
        print(f"{cfg.case}: {cfg.runs} runs x {cfg.episodes} episodes in {res.seconds:.1f} s "
              f"-> {res.folder / 'report.md'}", flush=True)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``reproduce`` command."""
    p = sub.add_parser("reproduce", help="run the paper's protocol and write its report",
                       description=__doc__.split("\n\n")[0])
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
    p.add_argument("--source-episodes", type=_positive_int("--source-episodes"), default=None,
                   help="episodes the source learns (default: the case's)")
    p.add_argument("--thresholds", type=_thresholds, default=None,
                   help="BSAS thresholds, comma-separated (default: the paper's)")
    p.add_argument("--order", choices=("given", "shuffle"), default="given")
    p.add_argument("--algorithm", choices=("bsas", "mbsas"), default="bsas")
    p.add_argument("--action-values", choices=("inherit", "centre"), default="inherit")
    p.add_argument("--transfer-tau", type=float, default=None,
                   help="a separate temperature for advised choices")
    p.add_argument("--map", default=None, help="grid-world map file")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_run)


