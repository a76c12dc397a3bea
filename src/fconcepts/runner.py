"""The executor: many independent runs, as cells (one condition on a block of runs) spread
over a backend, saved run by run, resumable.

A cell is a pure task of :mod:`fconcepts.backends` (a module-level function of its content;
shared inputs named by ``deps``), which a backend runs, handing each result to the driver,
which alone writes files: this machine's forked processes or Ray (a local instance bound to
127.0.0.1, or a cluster at ``--address``; shared inputs go once into its object store). The
same tasks run on both, so the backend changes where a number is computed, never the number.
``fconcepts sweep`` (:mod:`fconcepts.sweep`) runs its cells on the same backends.

Each finished run k is written atomically (temporary file, then rename) to
``runs/run_{k:05d}.npz`` in the case's output folder, holding every condition's episode arrays.
An interrupted invocation (Ctrl-C, SIGTERM, kill -9) leaves only complete files behind, and
the next invocation with the same parameters computes only the missing runs. Because run k
draws its seed from the root seed alone, the results are identical whatever the number of jobs
and whatever was resumed. Each run file carries the stamp of what produced it (the protocol and
the provenance record of :mod:`fconcepts.provenance`), so that a run file of other parameters,
code, versions or input files (copied in from elsewhere, say) is refused, never mixed in.

Files are written by :mod:`fconcepts.io` (temporary file, then rename; never named
``run_*.npz`` while half-written); the temporary files a dead process left behind are removed
when a run starts. On SIGTERM the runs saved so far stay and :class:`Terminated` goes up (the
CLI exits with 143); worker processes die with their parent, even after kill -9
(:mod:`fconcepts.backends`).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from multiprocessing import get_all_start_methods
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from fconcepts.backends import BACKENDS, Backend, ProcessesBackend, Task, make_backend
from fconcepts.errors import InputError
from fconcepts.io import atomic_savez, remove_stale_temporaries
from fconcepts.provenance import stamp_differences

log = logging.getLogger(__name__)

# run k of the given conditions -> its arrays, keyed "<condition>/<field>"
RunFn = Callable[[int, tuple[str, ...]], dict[str, np.ndarray]]
#: The entry of a run file that holds its stamp (JSON text): what produced it.
STAMP = "config_json"


class RunStore:
    """The per-run files of one case's output folder.

    With a ``stamp`` (JSON-ready: the protocol and the provenance record that produce the
    runs, :func:`fconcepts.provenance.stamp_differences`), every run file saved carries it as
    its entry :data:`STAMP`, and a complete file that carries another stamp, or none, is stale:
    :meth:`load` refuses it (:class:`~fconcepts.errors.InputError`), :meth:`stale` lists
    them. A file that does not read back is damaged, not stale: it is recomputed.
    """

    def __init__(self, folder: Path, stamp: dict[str, Any] | None = None) -> None:
        self.folder = Path(folder) / "runs"
        self.folder.mkdir(parents=True, exist_ok=True)
        self.stamp = None if stamp is None else json.loads(json.dumps(stamp))  # as stored

    def path(self, k: int) -> Path:
        return self.folder / f"run_{k:05d}.npz"

    def why_stale(self, path: Path) -> str | None:
        """Why the run file ``path`` is not this store's (the predicate of a sentence); None
        when it is, when the store has no stamp, or when the file does not read back."""
        if self.stamp is None:
            return None
        try:
            with np.load(path) as z:
                stored = json.loads(str(z[STAMP])) if STAMP in z.files else None
        except Exception:  # damaged: load() recomputes it
            return None
        return stamp_differences(stored, self.stamp)

    def stale(self) -> list[tuple[Path, str]]:
        """Every stale run file of the folder, with why (:meth:`why_stale`)."""
        out = []
        for p in sorted(self.folder.glob("run_*.npz")):
            why = self.why_stale(p)
            if why is not None:
                out.append((p, why))
        return out

    def load(self, k: int, keys: Iterable[str]) -> dict[str, np.ndarray] | None:
        """Run k's arrays, or None when absent or unreadable (it is then recomputed).

        Raises
        ------
        InputError
            When the file is complete but stale (:meth:`why_stale`).
        """
        p = self.path(k)
        if not p.exists():
            return None
        try:
            with np.load(p) as z:
                out = {key: z[key] for key in keys}
                stored = json.loads(str(z[STAMP])) if STAMP in z.files else None
        except Exception as exc:  # a damaged file is recomputed, never trusted
            log.warning("run file %s unreadable (%s); it will be recomputed", p, exc)
            return None
        why = None if self.stamp is None else stamp_differences(stored, self.stamp)
        if why is not None:
            raise InputError(stale_message(f"run file {p}", why))
        return out

    def save(self, k: int, arrays: dict[str, np.ndarray]) -> None:
        stamp = {} if self.stamp is None else {STAMP: np.array(json.dumps(self.stamp))}
        atomic_savez(self.path(k), {**arrays, **stamp})

    def clear(self) -> None:
        """Remove every run file (and temporary file) of the folder."""
        for p in self.folder.iterdir():
            if p.is_file() and (p.name.startswith("run_") or p.name.endswith(".tmp")):
                p.unlink()


def stale_message(what: str, why: str) -> str:
    """The one line refusing stale results: ``what`` (``"run file X"``), ``why``
    (:func:`fconcepts.provenance.stamp_differences`), and how to go on."""
    return f"{what} {why}: rerun with --overwrite to recompute, or choose another --out"


class Progress:
    """Runs done and time left: a bar on a terminal, plain lines otherwise."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None,
                 done: int = 0) -> None:
        self.total, self.label, self.done = total, label, done
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.monotonic()
        self.start_done = done
        self._last = -1.0

    def update(self, n: int = 1) -> None:
        self.done += n
        now = time.monotonic()
        finished = self.done >= self.total
        if not finished and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        rate = (self.done - self.start_done) / max(now - self.t0, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        if self.tty:
            width = 30
            fill = int(width * self.done / max(self.total, 1))
            self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (width - fill)}] "
                              f"{self.done}/{self.total} runs, {left:5.1f} s left ")
            if finished:
                self.stream.write("\n")
        else:
            self.stream.write(f"{self.label}: {self.done}/{self.total} runs done, "
                              f"{left:.1f} s left\n")
        self.stream.flush()


class Terminated(Exception):
    """Raised in the main process on SIGTERM while runs are computed (saved runs are kept)."""


_Terminated = Terminated  # the former private name


def _on_sigterm(signum, frame):  # noqa: ARG001
    raise Terminated("terminated by SIGTERM")


@dataclass(frozen=True)
class Cell:
    """One unit of work: one condition of a case and its parameters, on a block of runs.

    A cell is a pure task: each run ``k`` of it computes the condition from run k's own seed
    (:mod:`fconcepts.seeding`), so its result depends on its content only, never on where,
    when or beside what it runs; the runs of one condition are independent of the other
    conditions' (paired by their seeds only).
    """

    label: str
    condition: str
    runs: tuple[int, ...]


class Executor:
    """Runs the cells of a case on a backend and stores every finished run as it arrives.

    Parameters
    ----------
    jobs : int
        Processes (``"processes"`` backend): 1 runs in this process; the CPUs of a local Ray
        instance (``"ray"``).
    backend : {"processes", "ray"}
        Where the cells run: this machine's processes (fork), the default, or Ray
        (:class:`RayBackend`; the same tasks, the same numbers).
    stream : file, optional
        Where progress goes (stderr by default).
    address : str, optional
        The Ray cluster to join (``"auto"``, ``"HOST:PORT"``); None starts a local instance.
    """

    def __init__(self, jobs: int = 1, backend: str = "processes",
                 stream: TextIO | None = None, address: str | None = None) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.jobs, self.backend, self.stream = max(1, int(jobs)), backend, stream
        self.address = address

    def cells(self, label: str, conditions: tuple[str, ...], todo: list[int]) -> list[Cell]:
        """``todo`` cut into blocks (about eight per process, at most 25 runs each), one cell
        per condition and block, block by block (so that whole runs finish early)."""
        size = max(1, min(25, len(todo) // (self.jobs * 8)))
        return [Cell(label, c, tuple(todo[i:i + size])) for i in range(0, len(todo), size)
                for c in conditions]

    def run(self, make_run: Callable[[], RunFn], n_runs: int, store: RunStore,
            keys: list[str], conditions: tuple[str, ...],
            label: str = "runs") -> dict[int, dict[str, np.ndarray]]:
        """Compute every run not yet in ``store``; return all ``n_runs`` runs.

        ``make_run()`` builds, once per process, the function that computes run k of some
        conditions. A run is saved once all its ``conditions`` are done. On SIGTERM or Ctrl-C
        the saved runs stay and the error goes up.
        """
        results: dict[int, dict[str, np.ndarray]] = {}
        remove_stale_temporaries(store.folder)
        remove_stale_temporaries(store.folder.parent)
        for k in range(n_runs):
            r = store.load(k, keys)
            if r is not None:
                results[k] = r
        todo = [k for k in range(n_runs) if k not in results]
        if results:
            log.info("%s: %d of %d runs found on disk, resuming", label, len(results), n_runs)
        progress = Progress(n_runs, label, self.stream, done=len(results))
        if not todo:
            return results
        old = signal.signal(signal.SIGTERM, _on_sigterm)
        try:
            if self.backend == "ray":
                _run_tasks_for_runs(make_run, self.cells(label, conditions, todo), store,
                                    results, progress, len(conditions),
                                    make_backend("ray", self.jobs, self.address))
            elif self.jobs <= 1 or len(todo) == 1 or "fork" not in get_all_start_methods():
                run = make_run()
                for k in todo:
                    results[k] = run(k, conditions)
                    store.save(k, results[k])
                    progress.update()
            else:  # the same tasks as on Ray, on this machine's processes
                _run_tasks_for_runs(make_run, self.cells(label, conditions, todo), store,
                                    results, progress, len(conditions),
                                    ProcessesBackend(self.jobs))
        finally:
            signal.signal(signal.SIGTERM, old)
        return results


def _run_tasks_for_runs(make_run, cells, store, results, progress, n_conditions,
                        backend: Backend) -> None:
    """The executor's cells as tasks on ``backend``: ``make_run`` is shared with every task
    (once into a Ray object store), each run saved once all its conditions are done."""
    token = f"{os.getpid()}-{time.monotonic_ns()}"
    tasks = [Task(i, _executor_cell, (token, c), deps=("make_run",)) for i, c in enumerate(cells)]
    partial: dict[int, dict[str, np.ndarray]] = {}
    parts: dict[int, int] = {}

    def done(task: Task, out) -> None:
        for k, arrays in out:
            partial.setdefault(k, {}).update(arrays)
            parts[k] = parts.get(k, 0) + 1
            if parts[k] == n_conditions:  # every condition of run k: save it
                results[k] = partial.pop(k)
                store.save(k, results[k])
                progress.update()

    backend.run(tasks, done, {"make_run": make_run})


_BUILT: dict[str, RunFn] = {}


def _executor_cell(token: str, cell: Cell, make_run: Callable[[], RunFn]):
    """One executor cell: ``make_run()`` built once per process and invocation (``token``)."""
    if token not in _BUILT:
        _BUILT.clear()
        _BUILT[token] = make_run()
    run = _BUILT[token]
    return [(k, run(k, (cell.condition,))) for k in cell.runs]
