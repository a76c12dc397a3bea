"""Digests of the numbers a run produces, to show that a refactoring changes none of them.

A digest is the SHA-256 of an array's dtype, shape and bytes, so it moves with any bit of any
number and with nothing else (not with stamps, versions or file layouts). ``numbers`` reads one
case folder written by ``fconcepts compare`` (or ``reproduce``): every per-run array of every
condition, the source's tables, every concept of the hierarchy (counts, members, centres,
uncertainties, action values) and every number of ``metrics.csv``.

``python tests/digests.py FOLDER`` prints the digests of ``FOLDER/<case>`` for each case as
JSON (how ``tests/data/digests_compare.json`` was made, before the redesign).
"""

from __future__ import annotations

import csv
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

# the per-run fields of every condition (results.npz keys "<condition>_<field>")
RUN_FIELDS = ("returns", "lengths", "cut", "advised", "advised_optimal", "level_advised",
              "level_optimal", "greedy_return", "greedy_success")


def digest(a) -> str:
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()[:32]


def hierarchy_digests(h) -> dict[str, str]:
    """Per level: the concept count, and a digest of each kind of concept array."""
    out = {"counts": digest(np.array(h.counts(), np.int64))}
    for lv in h.levels:
        cs = lv.concepts
        out[f"L{lv.level}/eps"] = digest(np.array([lv.eps]))
        out[f"L{lv.level}/center_q"] = digest(np.array([c.center_q for c in cs]))
        out[f"L{lv.level}/center_u"] = digest(np.array([c.center_u for c in cs]))
        out[f"L{lv.level}/action_values"] = digest(np.array([c.action_values for c in cs]))
        out[f"L{lv.level}/weight"] = digest(np.array([c.weight for c in cs]))
        out[f"L{lv.level}/members"] = digest(np.concatenate(
            [np.array([len(c.states)], np.int64) for c in cs] + [c.states for c in cs]))
        out[f"L{lv.level}/children"] = digest(np.concatenate(
            [np.array([len(c.children)], np.int64) for c in cs] + [c.children for c in cs]))
    return out


def metrics_digest(path: Path) -> dict[str, str]:
    """One digest per metric row of ``metrics.csv``: its value, interval and p-value."""
    out = {}
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            nums = [float(row[k]) if row[k] else np.nan
                    for k in ("value", "ci_low", "ci_high", "p_value")]
            out[f"{row['condition']}/{row['metric']}"] = digest(np.array(nums))
    return out


def numbers(folder: Path, data: dict[str, dict[str, np.ndarray]] | None = None,
            hierarchy=None) -> dict[str, dict[str, str]]:
    """The digests of one case folder (``data``/``hierarchy`` given: those instead of the
    folder's ``results.npz``/``hierarchy.json``)."""
    from fconcepts.concept_files import load_hierarchy

    folder = Path(folder)
    if data is None:
        with np.load(folder / "results.npz") as z:
            conds = sorted({k.rsplit("_", 1)[0] for k in z.files if k.endswith("_returns")})
            data = {c: {f: z[f"{c}_{f}"] for f in RUN_FIELDS} for c in conds}
    runs = {f"{c}/{f}": digest(d[f]) for c, d in sorted(data.items()) for f in RUN_FIELDS}
    with np.load(folder / "source.npz") as z:
        source = {k: digest(z[k]) for k in ("Q", "U", "C", "returns")}
    h = hierarchy if hierarchy is not None else load_hierarchy(folder / "hierarchy.json")
    out = {"runs": runs, "source": source, "hierarchy": hierarchy_digests(h)}
    if (folder / "metrics.csv").exists():
        out["metrics"] = metrics_digest(folder / "metrics.csv")
    return out


if __name__ == "__main__":
    root = Path(sys.argv[1])
    print(json.dumps({case.name: numbers(case) for case in sorted(root.iterdir())
                      if (case / "results.npz").exists()}, indent=1, sort_keys=True))
