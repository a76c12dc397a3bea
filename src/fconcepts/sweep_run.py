"""The driver of a sweep (:mod:`fconcepts.sweep`): its cells run, stored and read back.

:func:`run_sweep` plans the sweep's cells and sources (:func:`fconcepts.sweep_cells.plan`; the
keys read every input file, so errors come before any work), runs those not yet stored as
tasks on a backend (:mod:`fconcepts.backends`: a source task per missing source, each cell
task after its source) and writes each result atomically as it arrives into the sweep's
:class:`Store` (``cells/<key>.npz``, ``sources/<key>.pkl``), so a rerun computes only what is
missing, whatever stopped the last one; on SIGTERM the saved cells stay. :func:`gather` reads
each setting's runs back for the reports (:mod:`fconcepts.sweep_report`).
"""

from __future__ import annotations

import json
import logging
import pickle
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from fconcepts import provenance
from fconcepts.backends import Task, make_backend
from fconcepts.errors import require
from fconcepts.experiments import RUN_FIELDS, Source
from fconcepts.io import atomic_savez, atomic_write, atomic_write_json, remove_stale_temporaries
from fconcepts.runner import _on_sigterm
from fconcepts.sweep import Setting, Sweep
from fconcepts.sweep_cells import Cell, cell_task, plan, source_task

log = logging.getLogger(__name__)


# ---- the driver -----------------------------------------------------------------------------

class Store:
    """A sweep's output folder: ``cells/<key>.npz``, ``sources/<key>.pkl`` (and ``.json``,
    what the reports read of a source), each written atomically."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.cells, self.sources = self.folder / "cells", self.folder / "sources"
        for d in (self.cells, self.sources):
            d.mkdir(parents=True, exist_ok=True)
            remove_stale_temporaries(d)

    def cell_path(self, key: str) -> Path:
        return self.cells / f"{key}.npz"

    def has_cell(self, key: str) -> bool:
        """Whether the cell ``key`` is stored whole (a damaged file is recomputed)."""
        if not self.cell_path(key).exists():
            return False
        try:
            with np.load(self.cell_path(key)) as z:
                return str(z["key"]) == key and set(RUN_FIELDS) <= set(z.files)
        except Exception as exc:
            log.warning("cell %s unreadable (%s); it will be recomputed", key, exc)
            return False

    def load_cell(self, key: str) -> dict[str, np.ndarray] | None:
        """The cell's arrays; None when absent, damaged or holding another key."""
        try:
            with np.load(self.cell_path(key)) as z:
                require(str(z["key"]) == key, "it holds another cell")
                return {f: z[f] for f in RUN_FIELDS}
        except Exception as exc:  # absent or damaged: recomputed, never trusted
            if self.cell_path(key).exists():
                log.warning("cell %s unreadable (%s); it will be recomputed", key, exc)
            return None

    def save_cell(self, cell: Cell, arrays: dict[str, np.ndarray]) -> None:
        atomic_savez(self.cell_path(cell.key), {**arrays, "key": np.array(cell.key)})

    def load_source(self, key: str) -> Source | None:
        try:
            with (self.sources / f"{key}.pkl").open("rb") as fh:
                return pickle.load(fh)
        except Exception:
            return None

    def source_summary(self, key: str) -> dict[str, Any] | None:
        try:
            return json.loads((self.sources / f"{key}.json").read_text())
        except (OSError, ValueError):
            return None

    def save_source(self, key: str, source: Source) -> None:
        atomic_write(self.sources / f"{key}.pkl", lambda fh: pickle.dump(source, fh), True)
        atomic_write_json(self.sources / f"{key}.json", summary_of(source))

    def clear(self) -> None:
        for d in (self.cells, self.sources):
            for p in d.iterdir():
                if p.is_file():
                    p.unlink()


def summary_of(source: Source) -> dict[str, Any]:
    """What the tables read of a source: its training steps, concepts per level, checks."""
    return {"steps": int(source.steps), "n_points": int(source.n_points),
            "concepts": [len(lv.concepts) for lv in source.hierarchy.levels],
            "greedy_success": float(source.greedy.success_rate)}


class SweepProgress:
    """Cells and runs done and time left: a bar on a terminal, plain lines otherwise."""

    def __init__(self, cells: int, runs: int, stream: TextIO | None = None,
                 done_cells: int = 0, done_runs: int = 0) -> None:
        self.cells, self.runs = cells, runs
        self.done_cells, self.done_runs, self.start = done_cells, done_runs, done_runs
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0, self._last = time.monotonic(), -1.0

    def update(self, runs: int) -> None:
        self.done_cells += 1
        self.done_runs += runs
        now, finished = time.monotonic(), self.done_cells >= self.cells
        if not finished and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        rate = (self.done_runs - self.start) / max(now - self.t0, 1e-9)
        left = (self.runs - self.done_runs) / rate if rate > 0 else float("nan")
        fill = int(30 * self.done_cells / max(self.cells, 1))
        text = (f"sweep [{'#' * fill}{'.' * (30 - fill)}] {self.done_cells}/{self.cells} cells, "
                f"{self.done_runs}/{self.runs} runs, {left:.1f} s left")
        self.stream.write(f"\r{text} " + ("\n" if finished else "") if self.tty else text + "\n")
        self.stream.flush()


@dataclass
class SweepRun:
    """What one invocation did: cells and sources computed now, and found on disk."""

    cells: list[Cell]
    computed_cells: int
    computed_sources: int
    seconds: float
    folder: Path


def run_sweep(sweep: Sweep, out: Path, backend: str = "processes", jobs: int = 1,
              address: str | None = None, overwrite: bool = False,
              stream: TextIO | None = None, reduce: bool = True) -> SweepRun:
    """Run every cell of ``sweep`` not yet in ``out`` on ``backend``, then (``reduce``) write
    ``metrics.csv``, ``summary.md`` and the figures."""
    t0 = time.perf_counter()
    out = Path(out)
    cells, source_cfgs = plan(sweep)  # the keys read every input file: errors before work
    executor = make_backend(backend, jobs, address)
    store = Store(out)
    if overwrite:
        store.clear()
    atomic_write_json(out / "sweep.json", {
        "format": "fconcepts.sweep", "version": 1, "file": sweep.text,
        "options": sweep.options, "swept": list(sweep.swept_keys),
        "settings": [{"swept": s.swept, "protocol": s.config.to_dict()}
                     for s in sweep.settings],
        "provenance": {"code": provenance.code_digest(), "versions": provenance.versions()},
        "command": " ".join(sys.argv)})
    # a cell shared by two settings (they differ only in the run count, say) runs once
    todo = list({c.key: c for c in cells if not store.has_cell(c.key)}.values())
    need = {c.source for c in todo}
    have = {k: s for k in need if (s := store.load_source(k)) is not None}
    tasks = [Task(("source", k), source_task, (source_cfgs[k],)) for k in sorted(need - set(have))]
    tasks += [Task(("cell", c.key), cell_task,
                   (sweep.settings[c.setting].config, c.condition, c.runs, c.source),
                   deps=(("source", c.source),)) for c in todo]
    unique = {c.key: c for c in cells}.values()
    total_runs, todo_runs = sum(len(c.runs) for c in unique), sum(len(c.runs) for c in todo)
    progress = SweepProgress(len(unique), total_runs, stream, len(unique) - len(todo),
                             total_runs - todo_runs)
    by_key = {c.key: c for c in todo}
    counts = {"cells": 0, "sources": 0}

    def done(task: Task, result: Any) -> None:
        kind, key = task.key
        if kind == "source":
            store.save_source(key, result)
            counts["sources"] += 1
        else:
            store.save_cell(by_key[key], result)
            counts["cells"] += 1
            progress.update(len(by_key[key].runs))

    if todo:
        old = signal.signal(signal.SIGTERM, _on_sigterm)  # saved cells stay; exit 143
        try:
            executor.run(tasks, done, {("source", k): s for k, s in have.items()})
        finally:
            signal.signal(signal.SIGTERM, old)
    result = SweepRun(cells, counts["cells"], counts["sources"], time.perf_counter() - t0, out)
    if reduce:
        from fconcepts.sweep_report import write_outputs

        write_outputs(sweep, store, cells)
    return result


def gather(sweep: Sweep, store: Store, cells: list[Cell]
           ) -> list[tuple[Setting, dict[str, dict[str, np.ndarray]], dict | None]]:
    """Each setting's runs (condition -> field -> (runs, ...)) and its source's summary."""
    out = []
    for i, s in enumerate(sweep.settings):
        mine = [c for c in cells if c.setting == i]
        data: dict[str, dict[str, list]] = {c: {f: [] for f in RUN_FIELDS}
                                            for c in s.config.conditions}
        for c in sorted(mine, key=lambda c: c.runs[0]):
            arrays = store.load_cell(c.key)
            require(arrays is not None, f"cell {c.key} of setting {s.swept} is missing from "
                                        f"{store.cells}; rerun the sweep to compute it")
            for f in RUN_FIELDS:
                data[c.condition][f].append(arrays[f])
        stacked = {c: {f: np.concatenate(v) for f, v in d.items()} for c, d in data.items()}
        out.append((s, stacked, store.source_summary(mine[0].source) if mine else None))
    return out
