"""The mutation check's score (docs/mutation.md) from its cosmic-ray sessions.

Usage: ``python benchmarks/mutation/report.py OUT SESSION...``. Reads the shards' sessions,
classifies each surviving mutant as equivalent or left by ``equivalent.toml`` (matched on the
module, the operator, the source line and the mutated line; the reason is written beside it),
and writes ``OUT/survivors.md`` (every survivor with its diff) and ``OUT/summary.json``. The score
is ``killed / (run - equivalent)``: a mutant is killed when the tests fail or time out.
"""

from __future__ import annotations

import json
import sys
import tomllib
from collections import Counter
from pathlib import Path

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import TestOutcome, WorkerOutcome

HERE = Path(__file__).resolve().parent


def changed_lines(diff: str) -> tuple[str, str]:
    """The original and the mutated text of the line a mutant changed (stripped)."""
    old = new = ""
    for line in diff.splitlines():
        if line.startswith("-") and not line.startswith("---") and not old:
            old = line[1:].strip()
        elif line.startswith("+") and not line.startswith("+++") and not new:
            new = line[1:].strip()
    return old, new


def classify(mutation, lines: tuple[str, str], known: list[dict]) -> dict | None:
    """The entry of ``equivalent.toml`` for a surviving mutant: the same module, operator,
    original line and, if the entry gives one, mutated line."""
    for k in known:
        if (k["module"] == str(mutation.module_path) and k["operator"] == mutation.operator_name
                and k["line"] == lines[0] and k.get("mutant", lines[1]) == lines[1]):
            return k
    return None


def main(out: str, sessions: list[str]) -> None:
    known = tomllib.loads((HERE / "equivalent.toml").read_text()).get("mutant", [])
    counts, per_module = Counter(), Counter()
    survivors = []
    for session in sessions:
        with use_db(session, WorkDB.Mode.open) as db:
            pending = len(db.pending_work_items)
            counts["pending"] += pending
            for item, result in db.completed_work_items:
                (mutation,) = item.mutations
                if result.worker_outcome == WorkerOutcome.SKIPPED:
                    counts["not selected"] += 1
                    continue
                counts["run"] += 1
                if result.test_outcome == TestOutcome.SURVIVED:
                    k = classify(mutation, changed_lines(result.diff or ""), known)
                    counts["equivalent" if k and k["kind"] == "equivalent" else "left"] += 1
                    per_module[str(mutation.module_path)] += 1
                    survivors.append((mutation, result, k))
                elif result.test_outcome == TestOutcome.INCOMPETENT:
                    counts["incompetent"] += 1  # could not be run: counted as killed
                    counts["killed"] += 1
                else:
                    counts["killed"] += 1
    denominator = counts["run"] - counts["equivalent"]
    score = counts["killed"] / denominator if denominator else float("nan")
    summary = {**counts, "survived": len(survivors), "score": score,
               "survivors_per_module": dict(per_module)}
    Path(out).mkdir(parents=True, exist_ok=True)
    Path(out, "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    with open(Path(out, "survivors.md"), "w") as f:
        for mutation, result, k in sorted(survivors, key=lambda t: (
                str(t[0].module_path), t[0].start_pos)):
            verdict = f"{k['kind']}: {k['reason']}" if k else "UNCLASSIFIED"
            f.write(f"## {mutation.module_path}:{mutation.start_pos[0]} "
                    f"{mutation.operator_name} #{mutation.occurrence}\n\n{verdict}\n\n"
                    f"```diff\n{result.diff}\n```\n\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
