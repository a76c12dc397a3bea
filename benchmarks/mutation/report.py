"""The mutation check's score (docs/mutation.md) from its cosmic-ray sessions.

Usage: ``python benchmarks/mutation/report.py OUT SESSION...``. Reads the shards' sessions,
classifies each surviving mutant as equivalent or left by ``equivalent.toml`` (matched on the
module, the operator and the mutated source line; the reason is written beside it), and
writes ``OUT/survivors.md`` (every survivor with its diff) and ``OUT/summary.json``. The score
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


def mutated_line(diff: str) -> str:
    """The original text of the line a mutant changed (its diff's first removed line)."""
    for line in diff.splitlines():
        if line.startswith("-") and not line.startswith("---"):
            return line[1:].strip()
    return ""


def classify(mutation, line: str, known: list[dict]) -> dict | None:
    for k in known:
        if (k["module"] == str(mutation.module_path) and k["operator"] == mutation.operator_name
                and k["line"] == line):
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
                    line = mutated_line(result.diff or "")
                    k = classify(mutation, line, known)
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
