"""``fconcepts bench``: run the benchmarks shipped in :mod:`fconcepts.bench`.

Each ``fconcepts/bench/bench_*.py`` offers ``run(quick: bool) -> list[dict]`` returning records
``{"name", "value", "unit", "params"}``; a folder named by ``$FCONCEPTS_BENCHMARKS`` may add
``bench_*.py`` files of one's own. With ``--json`` each record is printed as one JSON line.
Speed is measured here, never in timed tests; figures are best compared as the ratios the
benchmarks report against a baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import pkgutil
import sys
from collections.abc import Callable
from pathlib import Path

from fconcepts.errors import InputError


def benchmarks() -> dict[str, Callable[[], object]]:
    """Name -> loader of every benchmark module: the package's, then ``$FCONCEPTS_BENCHMARKS``'s."""
    import fconcepts.bench as package

    found: dict[str, Callable[[], object]] = {}
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda i: i.name):
        if info.name.startswith("bench_"):
            found[info.name] = lambda n=info.name: importlib.import_module(f"fconcepts.bench.{n}")
    extra = os.environ.get("FCONCEPTS_BENCHMARKS")
    if extra:
        folder = Path(extra)
        if not folder.is_dir():
            raise InputError(f"FCONCEPTS_BENCHMARKS={extra}: not a folder; point it to a folder "
                             "of bench_*.py files, or unset it")
        for path in sorted(folder.glob("bench_*.py")):
            found[path.stem] = lambda p=path: _load(p)
    return found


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
    found = benchmarks()
    names = [n for n in found if not args.only or args.only in n]
    if not names:
        raise InputError(f"no benchmark matches --only {args.only!r}; the benchmarks are "
                         f"{', '.join(found)}")
    for name in names:
        for rec in found[name]().run(quick=args.quick):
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
