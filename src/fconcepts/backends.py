"""Where tasks run: pure tasks (:class:`Task`) on a backend (:class:`Backend`), this machine's
processes or a Ray cluster.

A :class:`Task` is pure: a module-level function (shipped by reference) of its arguments and
of the values its ``deps`` name (shared inputs, or the results of other tasks); it returns its
result and writes nothing. A :class:`Backend` runs a list of tasks, each after the tasks it
depends on, and hands every result to the driver as it arrives (in any order); the driver
alone writes files. :class:`ProcessesBackend` runs them on this machine's forked processes
(their workers inherit the shared values, never pickled, and die with their parent, even after
kill -9); :class:`RayBackend` on a local Ray instance bound to 127.0.0.1 or a cluster at
``--address`` (each shared value once into its object store; a task whose worker died is
retried). The same tasks run on both, so the backend changes where a number is computed,
never the number. The executor (:mod:`fconcepts.runner`) and the sweeps
(:mod:`fconcepts.sweep_run`) run their cells on them; :func:`make_backend` builds one by name.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_all_start_methods, get_context
from typing import Any

from fconcepts.errors import InputError

#: The backends an :class:`Executor` (and a sweep) runs its tasks on: this machine's processes,
#: or a Ray cluster (:class:`RayBackend`; ``pip install 'functional-concepts[ray]'``).
BACKENDS = ("processes", "ray")


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent: int) -> None:
    """Make this worker end when the parent process does, even by kill -9.

    Without it a killed parent leaves its workers blocked for ever on the task queue. Linux:
    ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; elsewhere a daemon thread watches the parent's pid.
    """
    done = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            done = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            done = False
    if not done:
        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True, name="parent-watch").start()
    if os.getppid() != parent:  # the parent died before the above took effect
        os._exit(1)


# ---- tasks and backends ------------------------------------------------------------------------

@dataclass(frozen=True)
class Task:
    """A pure task: ``fn(*args, *deps)``, where ``deps`` name shared values or the results of
    other tasks (by their ``key``). ``fn`` is a module-level function, so that any backend can
    ship it by reference; a task returns its result and writes nothing (the driver stores)."""

    key: Any
    fn: Callable[..., Any]
    args: tuple = ()
    deps: tuple = ()


class Backend:
    """Where tasks run. :meth:`run` calls ``on_result(task, result)`` in the driver as each
    task finishes (in any order); a task whose ``deps`` name another task runs after it."""

    def run(self, tasks: list[Task], on_result: Callable[[Task, Any], None],
            shared: dict[str, Any] | None = None) -> None:  # pragma: no cover - interface
        raise NotImplementedError


def _waves(tasks: list[Task], known: set) -> list[list[Task]]:
    """``tasks`` in waves: each task after every task it depends on."""
    out, left, known = [], list(tasks), set(known)
    while left:
        wave = [t for t in left if all(d in known for d in t.deps)]
        if not wave:
            missing = sorted({str(d) for t in left for d in t.deps if d not in known})
            raise ValueError(f"tasks depend on unknown keys: {missing[:5]}")
        out.append(wave)
        known |= {t.key for t in wave}
        left = [t for t in left if t.key not in known]
    return out


_SHARED: dict[Any, Any] = {}


def _init_task_worker(shared: dict[Any, Any], parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent)
    _SHARED.clear()
    _SHARED.update(shared)  # inherited through fork, never pickled


def _call_task(task: Task) -> tuple[Any, Any]:
    return task.key, task.fn(*task.args, *(_SHARED[d] for d in task.deps))


class ProcessesBackend(Backend):
    """This machine's processes (fork: each wave's workers inherit the shared values and the
    results of the waves before it, never pickled); ``jobs`` 1 runs in the driver."""

    def __init__(self, jobs: int = 1) -> None:
        self.jobs = max(1, int(jobs))

    def run(self, tasks, on_result, shared=None) -> None:
        values = dict(shared or {})
        needed = {d for t in tasks for d in t.deps}
        for wave in _waves(tasks, set(values)):
            by_key = {t.key: t for t in wave}

            def take(key, result, by_key=by_key):
                if key in needed:
                    values[key] = result
                on_result(by_key[key], result)

            if self.jobs <= 1 or len(wave) == 1 or "fork" not in get_all_start_methods():
                for t in wave:
                    take(t.key, t.fn(*t.args, *(values[d] for d in t.deps)))
            else:
                _pool_tasks(wave, values, self.jobs, take)


def _pool_tasks(wave: list[Task], values: dict, jobs: int, take) -> None:
    ctx = get_context("fork")
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(wave)), mp_context=ctx,
                               initializer=_init_task_worker, initargs=(values, os.getpid()))
    try:
        pending = {pool.submit(_call_task, t) for t in wave}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                take(*fut.result())
    except BaseException:
        _kill_pool(pool)
        raise
    pool.shutdown(wait=True)


def _kill_pool(pool: ProcessPoolExecutor) -> None:
    """End a pool's workers now and reap them, so that none outlives the command."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:  # reap them, so that none outlives the command
        p.join(timeout=5)
    # Let the pool's manager thread see its dead workers and close its pipes now: if it
    # did so while the interpreter exits, concurrent.futures' exit hook could write to a
    # pipe being closed and print a traceback ("Bad file descriptor").
    if manager is not None:
        manager.join(timeout=5)


#: How to install Ray, for the message of ``--backend ray`` without it.
RAY_INSTALL = "pip install 'functional-concepts[ray]'"
#: Retries of a Ray task whose worker died (killed, out of memory): a task is pure, so a
#: retry gives the same result.
RAY_RETRIES = 5


def import_ray(local: bool = False):
    """The ``ray`` module, with its usage statistics off (and, ``local``, a node of this
    machine on 127.0.0.1 only: Ray reads both when it is first imported); an
    :class:`InputError` saying how to install it when it is missing."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if local:  # Ray's node address: the loopback, as on the systems it keeps local
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise InputError(f"--backend ray needs Ray, which is not installed: {RAY_INSTALL} "
                         "(or use --backend processes)") from None
    return ray


def start_ray(address: str | None = None, cpus: int | None = None) -> bool:
    """Connect to the Ray cluster at ``address``, or start a local instance bound to
    127.0.0.1 with ``cpus`` CPUs, no dashboard and no usage statistics. Returns whether this
    call started it (so that only its starter shuts it down); a Ray already initialised in
    this process is used as it is."""
    ray = import_ray(local=address is None)
    if ray.is_initialized():
        return False
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                          "logging_level": logging.WARNING, "configure_logging": False}
    if address is None:
        kw.update(num_cpus=cpus, _node_ip_address="127.0.0.1")
    else:
        kw["address"] = address
    try:
        ray.init(**kw)
    except ConnectionError as exc:
        raise InputError(f"--address {address}: no Ray cluster there ({exc}); start one with "
                         "`ray start --head`, or leave --address out for a local "
                         "instance") from None
    return True


class RayBackend(Backend):
    """A Ray cluster: each task a Ray task (retried if its worker dies), each shared value and
    each result another task depends on put once into the object store and handed to the
    tasks by reference; the driver only schedules and stores."""

    def __init__(self, jobs: int | None = None, address: str | None = None) -> None:
        self.jobs, self.address = jobs, address

    def run(self, tasks, on_result, shared=None) -> None:
        # started once per process; Ray's own exit hook shuts a local instance down
        start_ray(self.address, self.jobs)
        ray = import_ray()
        remote = ray.remote(max_retries=RAY_RETRIES)(_ray_call)
        refs = {k: ray.put(v) for k, v in (shared or {}).items()}
        needed = {d for t in tasks for d in t.deps}
        pending: dict[Any, Task] = {}
        try:
            for wave in _waves(tasks, set(refs)):
                for t in wave:
                    ref = remote.remote(t.fn, t.args, *(refs[d] for d in t.deps))
                    if t.key in needed:  # only what a task depends on stays referenced
                        refs[t.key] = ref
                    pending[ref] = t
            while pending:
                done, _ = ray.wait(list(pending), num_returns=min(len(pending), 8),
                                   timeout=0.2)
                for ref in done:
                    on_result(pending.pop(ref), ray.get(ref))
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise


def _ray_call(fn, args, *deps):
    return fn(*args, *deps)


def make_backend(name: str, jobs: int = 1, address: str | None = None) -> Backend:
    """The backend ``name`` (:data:`BACKENDS`) with ``jobs`` workers (a local Ray's CPUs)."""
    if name == "processes":
        if address is not None:
            raise InputError("--address is for --backend ray; leave it out with processes")
        return ProcessesBackend(jobs)
    if name == "ray":
        import_ray(local=address is None)  # says how to install it, before any work
        return RayBackend(jobs, address)
    raise InputError(f"--backend must be one of {', '.join(BACKENDS)}, got {name!r}")
