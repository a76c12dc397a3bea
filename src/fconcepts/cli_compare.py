"""``fconcepts compare CASE|all``: all conditions, the transfer metrics, the tables.

Same flags as ``reproduce``; by default every condition the runner knows, into
``results/compare/<case>/``: the reproduction's outputs plus ``metrics.csv``, ``compare.md``
and the ``curves_all*`` figures; with ``--sources K``, into ``<case>-K-sources/``: one such
folder per source and the tables pooled over them. Interrupted runs resume like
``reproduce``'s.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fconcepts.cli_protocol import ExperimentCommand, number_type
from fconcepts.conditions import CONDITIONS
from fconcepts.experiments import ProtocolConfig


def add_baseline(cfg: ProtocolConfig) -> ProtocolConfig:
    """The protocol with ``none`` among its conditions, saying so when it was missing."""
    from fconcepts.compare import BASELINE, with_baseline

    cfg, added = with_baseline(cfg)
    if added:
        print(f"compare {cfg.spec.name}: added `{BASELINE}`, the baseline every difference is "
              "measured against (in the same paired runs)", flush=True)
    return cfg


def run_case(cfg: ProtocolConfig, args: argparse.Namespace, jobs: int):
    """Run one case's conditions and write its metrics and tables (with ``--sources K``:
    once per source, then the tables pooled over the sources)."""
    from fconcepts.compare import pool, write_compare
    from fconcepts.reproduce import run_case as run
    from fconcepts.sensitivity import other_sources

    figures = not args.no_figures
    where = {"backend": args.backend, "address": args.address}
    if args.sources == 1:
        res = run(cfg, Path(args.out), jobs=jobs, overwrite=args.overwrite, figures=figures,
                  **where)
    else:
        folder = Path(args.out) / f"{cfg.spec.name}-{args.sources}-sources"
        results = []
        for seed in (cfg.source_seed, *other_sources(cfg, args.sources - 1)):
            one = cfg.with_(source_seed=seed)
            label = "spawned" if seed is None else seed
            results.append(run(one, folder / f"source-{label}", jobs=jobs,
                               overwrite=args.overwrite, figures=figures, **where))
            write_compare(results[-1], n_resamples=args.resamples, figures=figures)
        folder.mkdir(parents=True, exist_ok=True)
        res = pool(results, folder)
    rows = write_compare(res, n_resamples=args.resamples, figures=figures)
    na = res.not_applicable
    for c, why in na.items():
        print(f"{res.config.spec.name}: `{c}` n/a: {why}", flush=True)
    print(f"{res.config.spec.name}: {len(cfg.conditions) - len(na)} conditions x {cfg.runs} runs"
          + (f" x {args.sources} sources" if args.sources > 1 else "")
          + f" in {res.seconds:.1f} s -> {res.folder / 'compare.md'}", flush=True)
    return rows


def finish(outs: list, cfgs: list[ProtocolConfig], args: argparse.Namespace) -> None:
    """The combined tables of several cases, and the jumpstart summary."""
    from fconcepts.compare import summary_lines, write_combined

    rows = [r for case_rows in outs for r in case_rows]
    if len(cfgs) > 1:
        write_combined(Path(args.out), rows, [c.spec.name for c in cfgs])
    print("\n".join(summary_lines(rows)))


def _extra(p: argparse.ArgumentParser) -> None:
    p.add_argument("--resamples", type=number_type(int, "--resamples", 1), default=1000,
                   help="bootstrap resamples per interval (default 1000)")
    p.add_argument("--sources", type=number_type(int, "--sources", 1), default=1,
                   help="train K sources (the protocol's and K - 1 others: 1001.. in "
                        "development, the next evaluation indices' under --evaluation), run "
                        "the same paired runs with each, and pool the tables with a nested "
                        "bootstrap over sources then runs (default 1)")


COMMAND = ExperimentCommand(
    "compare", "all conditions with the field's transfer metrics", __doc__.split("\n\n")[0],
    run_case, defaults={"conditions": tuple(CONDITIONS), "out": "results/compare"},
    extra=_extra, finish=finish, prepare=add_baseline)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` command."""
    COMMAND.register(sub)
