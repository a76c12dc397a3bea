"""``fconcepts sweep FILE``: a grid of protocols from a TOML file, on this machine's processes
or on a Ray cluster; resumable, the same numbers wherever it runs (``docs/sweeps.md``).

Outputs in ``--out`` (default ``results/sweep``): ``metrics.csv`` (the swept keys, then
condition, metric, value, ci_low, ci_high, p_value, p_holm, ci_method), ``summary.md``,
``figures/`` (each metric against each swept parameter), ``sweep.json`` (the file and every
setting's protocol), and the cells and sources (``cells/``, ``sources/``) a rerun resumes from.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fconcepts.backends import BACKENDS
from fconcepts.cli_protocol import check_jobs, number_type


def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--address`` (every command that runs cells)."""
    p.add_argument("--backend", choices=BACKENDS, default="processes",
                   help="where the cells run: this machine's processes (default), or Ray "
                        "(pip install 'functional-concepts[ray]')")
    p.add_argument("--address", default=None,
                   help="with --backend ray: the cluster to join ('auto', or HOST:PORT of its "
                        "head); default: a local Ray instance bound to 127.0.0.1")


def _run(args: argparse.Namespace) -> int:
    from fconcepts.backends import make_backend
    from fconcepts.sweep import load_sweep
    from fconcepts.sweep_cells import plan
    from fconcepts.sweep_run import run_sweep

    jobs = check_jobs(args.jobs)
    sweep = load_sweep(args.file)
    make_backend(args.backend, jobs, args.address)  # a missing Ray: said before any work
    if args.dry_run:
        cells, sources = plan(sweep)
        runs = sum(len(c.runs) for c in cells)
        print(f"sweep {args.file}: {len(sweep.settings)} settings, {len(sources)} sources, "
              f"{len(cells)} cells ({runs} condition-runs) into {args.out}; nothing run "
              "(--dry-run)")
        return 0
    res = run_sweep(sweep, Path(args.out), backend=args.backend, jobs=jobs,
                    address=args.address, overwrite=args.overwrite)
    print(f"sweep: {len(sweep.settings)} settings, {len(res.cells)} cells "
          f"({res.computed_cells} computed, {len(res.cells) - res.computed_cells} found), "
          f"{res.computed_sources} sources trained, in {res.seconds:.1f} s -> "
          f"{Path(args.out) / 'metrics.csv'}", flush=True)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` command."""
    p = sub.add_parser("sweep", help="run a grid of protocols from a TOML sweep file",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="the sweep file (TOML; docs/sweeps.md)")
    p.add_argument("--out", default="results/sweep", help="output folder (default "
                                                          "results/sweep)")
    p.add_argument("--jobs", type=number_type(int, "--jobs", 1), default=None,
                   help="processes, or a local Ray instance's CPUs (default: all cores)")
    p.add_argument("--overwrite", action="store_true",
                   help="remove the folder's cells and sources and compute them again")
    p.add_argument("--dry-run", action="store_true",
                   help="check the file, say what would run, and run nothing")
    add_backend_arguments(p)
    p.set_defaults(func=_run)
