"""Select the mutants of one shard of the mutation check (docs/mutation.md).

Usage: ``python benchmarks/mutation/pick.py CONFIG SESSION K N``. Marks as skipped, in the
cosmic-ray session ``SESSION`` (made by ``cosmic-ray init CONFIG SESSION``):

- the mutants of the operators ``[cosmic-ray.filters.operators-filter] exclude-operators``
  names (the same key and rule as cosmic-ray's own ``cr-filter-operators``), and those on the
  lines ``[selection] skip-lines`` matches (decorators);
- in the learning kernel, the mutants of lines that are not transfer or identification code:
  every mutant of the functions ``[selection] functions`` names is kept, and in the others
  only the lines matching ``[selection] line-pattern``;
- the mutants of the other shards: shard ``K`` of ``N`` keeps those whose (module, operator,
  occurrence) hash to ``K``, so that ``N`` copies of the code can run in parallel.
"""

from __future__ import annotations

import re
import sys
import tomllib
import zlib
from pathlib import Path

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import WorkerOutcome, WorkResult


def selected(mutation, exclude: re.Pattern, skip: re.Pattern, partial: dict,
             lines: dict) -> bool:
    """Whether ``mutation`` is one the check runs (shards aside)."""
    path = str(mutation.module_path)
    line = lines[path][mutation.start_pos[0] - 1]
    if exclude.match(mutation.operator_name) or skip.search(line):
        return False
    if path not in partial:
        return True
    functions, pattern = partial[path]
    return mutation.definition_name in functions or bool(pattern.search(line))


def shard_of(mutation, n: int) -> int:
    key = f"{mutation.module_path}:{mutation.operator_name}:{mutation.occurrence}"
    return zlib.crc32(key.encode()) % n


def main(config: str, session: str, k: int, n: int) -> None:
    cfg = tomllib.loads(Path(config).read_text())
    excluded = cfg["cosmic-ray"]["filters"]["operators-filter"]["exclude-operators"]
    exclude = re.compile("|".join(f"(?:{e})" for e in excluded))
    partial = {p["module"]: (set(p["functions"]), re.compile(p["line-pattern"]))
               for p in cfg["selection"]["partial"]}
    skip_lines = re.compile(cfg["selection"]["skip-lines"])
    lines = {path: Path(path).read_text().splitlines()
             for path in cfg["cosmic-ray"]["module-path"]}
    skip, kept = [], 0
    with use_db(session, WorkDB.Mode.open) as db:
        for item in db.pending_work_items:
            (mutation,) = item.mutations
            if (selected(mutation, exclude, skip_lines, partial, lines)
                    and shard_of(mutation, n) == k):
                kept += 1
            else:
                skip.append(item.job_id)
        if skip:
            db.set_multiple_results(skip, WorkResult(output="not selected",
                                                     worker_outcome=WorkerOutcome.SKIPPED))
    print(f"shard {k}/{n}: {kept} mutants selected, {len(skip)} skipped")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
