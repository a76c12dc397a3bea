"""Running many independent runs: spread over processes, saved one by one, resumable.

Each finished run k is written atomically (temporary file, then rename) to
``runs/run_{k:05d}.npz`` in the case's output folder, holding every condition's episode arrays.
An interrupted invocation (Ctrl-C, SIGTERM, kill -9) leaves only complete files behind, and
the next invocation with the same parameters computes only the missing runs. Because run k
draws its seed from the root seed alone, the results are identical whatever the number of jobs
and whatever was resumed.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_all_start_methods, get_context
from pathlib import Path
from typing import Any, TextIO

import numpy as np

log = logging.getLogger(__name__)

RunFn = Callable[[int], dict[str, np.ndarray]]


def atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an ``.npz`` so that ``path`` is either absent or complete."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    """Write a text file so that ``path`` is either absent or complete."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class RunStore:
    """The per-run files of one case's output folder."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder) / "runs"
        self.folder.mkdir(parents=True, exist_ok=True)

    def path(self, k: int) -> Path:
        return self.folder / f"run_{k:05d}.npz"

    def load(self, k: int, keys: Iterable[str]) -> dict[str, np.ndarray] | None:
        """Run k's arrays, or None when absent or unreadable (it is then recomputed)."""
        p = self.path(k)
        if not p.exists():
            return None
        try:
            with np.load(p) as z:
                out = {key: z[key] for key in keys}
        except Exception as exc:  # a damaged file is recomputed, never trusted
            log.warning("run file %s unreadable (%s); it will be recomputed", p, exc)
            return None
        return out

    def save(self, k: int, arrays: dict[str, np.ndarray]) -> None:
        atomic_savez(self.path(k), arrays)

    def clear(self) -> None:
        for p in self.folder.glob("*"):
            p.unlink()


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


_WORKER: dict[str, Any] = {}


def _init_worker(make_run: Callable[[], RunFn]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    _WORKER["run"] = make_run()


def _run_chunk(ks: list[int]) -> list[tuple[int, dict[str, np.ndarray]]]:
    run = _WORKER["run"]
    return [(k, run(k)) for k in ks]


class _Terminated(Exception):
    pass


def _on_sigterm(signum, frame):  # noqa: ARG001
    raise _Terminated()


def run_all(make_run: Callable[[], RunFn], n_runs: int, store: RunStore, keys: list[str],
            jobs: int, label: str = "runs", stream: TextIO | None = None
            ) -> dict[int, dict[str, np.ndarray]]:
    """Compute every run not yet in ``store``, with ``jobs`` processes; return all runs.

    ``make_run()`` builds, once per process, the function that computes run k. Finished runs
    are saved as they arrive. On SIGTERM or Ctrl-C the saved runs stay and the error goes up.
    """
    results: dict[int, dict[str, np.ndarray]] = {}
    for k in range(n_runs):
        r = store.load(k, keys)
        if r is not None:
            results[k] = r
    todo = [k for k in range(n_runs) if k not in results]
    if results:
        log.info("%s: %d of %d runs found on disk, resuming", label, len(results), n_runs)
    progress = Progress(n_runs, label, stream, done=len(results))
    if not todo:
        return results
    old = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if jobs <= 1 or len(todo) == 1 or "fork" not in get_all_start_methods():
            run = make_run()
            for k in todo:
                results[k] = run(k)
                store.save(k, results[k])
                progress.update()
        else:
            _run_parallel(make_run, todo, store, results, jobs, progress)
    finally:
        signal.signal(signal.SIGTERM, old)
    return results


def _run_parallel(make_run, todo, store, results, jobs, progress) -> None:
    size = max(1, min(25, len(todo) // (jobs * 8)))
    chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
    # fork: workers inherit the world and the hierarchy (and the loaded kernels) for free
    ctx = get_context("fork") if "fork" in get_all_start_methods() else None
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                               initargs=(make_run,))
    try:
        pending = {pool.submit(_run_chunk, c) for c in chunks}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                for k, arrays in fut.result():
                    results[k] = arrays
                    store.save(k, arrays)
                    progress.update()
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for p in list(getattr(pool, "_processes", {}).values()):
            p.terminate()
        raise
    pool.shutdown(wait=True)
