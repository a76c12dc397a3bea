"""``fconcepts bench``: run the benchmarks in the repository's ``benchmarks/`` folder.

Each ``benchmarks/bench_*.py`` offers ``run(quick: bool) -> list[dict]`` returning records
``{"name", "value", "unit", "params"}``. With ``--json`` each record is printed as one JSON line.
Speed is measured here, never in timed tests; figures are best compared as the ratios the
benchmarks report against a baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
from pathlib import Path

from fconcepts.errors import InputError


def benchmarks_dir() -> Path:
    """The ``benchmarks/`` folder: ``$FCONCEPTS_BENCHMARKS`` or the source checkout's."""
    env = os.environ.get("FCONCEPTS_BENCHMARKS")
    path = Path(env) if env else Path(__file__).resolve().parents[2] / "benchmarks"
    if not path.is_dir():
        raise InputError(f"benchmarks folder {path} not found: run from a source checkout or "
                         "set FCONCEPTS_BENCHMARKS to the repository's benchmarks/ folder")
    return path


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"fconcepts_bench_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(path.parent))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module


def _fmt(value: float) -> str:
    v = float(value)
    return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.4g}"


def _run(args: argparse.Namespace) -> int:
    files = sorted(benchmarks_dir().glob("bench_*.py"))
    if args.only:
        files = [f for f in files if args.only in f.stem]
        if not files:
            raise InputError(f"no benchmark matches --only {args.only!r}")
    for path in files:
        for rec in _load(path).run(quick=args.quick):
            rec = {**rec, "value": float(rec["value"])}
            if args.json:
                print(json.dumps(rec, default=str), flush=True)
            else:
                params = ", ".join(f"{k}={v}" for k, v in rec.get("params", {}).items())
                print(f"{rec['name']:<40} {_fmt(rec['value']):>14} {rec['unit']:<10} {params}",
                      flush=True)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bench`` command."""
    p = sub.add_parser("bench", help="run the speed and memory benchmarks",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="smaller sizes, for a fast look")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--only", metavar="NAME", help="only benchmarks whose file name contains NAME")
    p.set_defaults(func=_run)
