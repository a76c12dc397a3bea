"""``fconcepts compare gridworld|taxi|all``: all conditions, the transfer metrics, the tables.

Same flags as ``reproduce``; by default every condition the runner knows, into
``results/compare/<case>/``: the reproduction's outputs plus ``metrics.csv``, ``compare.md``
and ``curves_all.png``. Interrupted runs resume like ``reproduce``'s.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from fconcepts.cli_reproduce import add_protocol_arguments, configs_from_args
from fconcepts.conditions import CONDITIONS


def _run(args: argparse.Namespace) -> int:
    from fconcepts.compare import summary_lines, write_combined, write_compare
    from fconcepts.reproduce import run_case

    jobs = args.jobs or os.cpu_count() or 1
    out = Path(args.out)
    rows, cases = [], []
    for cfg in configs_from_args(args):
        res = run_case(cfg, out, jobs=jobs, overwrite=args.overwrite,
                       figures=not args.no_figures)
        case_rows = write_compare(res, n_resamples=args.resamples, figures=not args.no_figures)
        rows += case_rows
        cases.append(cfg.case)
        print(f"{cfg.case}: {len(cfg.conditions)} conditions x {cfg.runs} runs in "
              f"{res.seconds:.1f} s -> {res.folder / 'compare.md'}", flush=True)
    if len(cases) > 1:
        write_combined(out, rows, cases)
    print("\n".join(summary_lines(rows)))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` command."""
    p = sub.add_parser("compare", help="all conditions with the field's transfer metrics",
                       description=__doc__.split("\n\n")[0])
    add_protocol_arguments(p, tuple(CONDITIONS))
    p.set_defaults(out="results/compare")
    p.add_argument("--resamples", type=int, default=1000,
                   help="bootstrap resamples per interval (default 1000)")
    p.set_defaults(func=_run)
