"""Sweep throughput (issue 16): one sweep of at least 200 cells on the processes backend and
on a local Ray instance with as many CPUs, in one command; condition-runs per second of each
and their ratio (goal: Ray at least 0.8 of processes), Ray's start-up reported apart.

The sweep: the grid world, ``none`` and ``hierarchy`` on paired runs, 5 source seeds x 5
transfer temperatures (25 settings, 5 sources), runs in blocks of ``block_runs``; 200 cells.
Each backend first runs a small warm-up sweep (its workers import the package and load the
cached kernels), which is start-up, not throughput; then the measured sweep into a fresh
folder, its outputs not reduced (``reduce=False``: the driver's tables are the same on both).
Ray's start-up is the time to start its local instance plus its warm-up sweep.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

SWEEP = """
case = "gridworld"
conditions = ["none", "hierarchy"]
runs = {runs}
episodes = {episodes}
source_episodes = {source_episodes}
greedy_episodes = 20
source_seed = [1, 2, 3, 4, 5]
transfer_tau = [1.0, 0.5, 0.2, 0.1, 0.05]
[sweep]
block_runs = {block}
figures = false
"""
#: The measured sweep's sizes (quick: the same 200 cells, shorter runs).
FULL = {"runs": 40, "episodes": 300, "source_episodes": 2000, "block": 10}
QUICK = {"runs": 40, "episodes": 60, "source_episodes": 500, "block": 10}
RATIO_GOAL = 0.8


def _timed(backend: str, text: str, folder: Path, jobs: int) -> tuple[float, int, int]:
    from fconcepts.sweep import parse_sweep
    from fconcepts.sweep_run import run_sweep

    shutil.rmtree(folder, ignore_errors=True)
    sweep = parse_sweep(text)
    with open(os.devnull, "w") as null:
        t0 = time.perf_counter()
        res = run_sweep(sweep, folder, backend=backend, jobs=jobs, reduce=False, stream=null)
    return time.perf_counter() - t0, sum(len(c.runs) for c in res.cells), len(res.cells)


def run(quick: bool = False) -> list[dict]:
    """The records of ``fconcepts bench``."""
    from fconcepts.backends import import_ray, start_ray

    sizes = QUICK if quick else FULL
    text = SWEEP.format(**sizes)
    warm = SWEEP.format(runs=2, episodes=5, source_episodes=50, block=1)
    jobs = os.cpu_count() or 1
    params = {**sizes, "jobs": jobs, "settings": 25, "sources": 5}
    out = []
    with tempfile.TemporaryDirectory(prefix="fconcepts-bench-sweep-") as tmp:
        root = Path(tmp)
        _timed("processes", warm, root / "warm-p", jobs)
        seconds_p, runs, cells = _timed("processes", text, root / "p", jobs)
        t0 = time.perf_counter()
        start_ray(None, jobs)
        started = time.perf_counter() - t0
        warm_r = _timed("ray", warm, root / "warm-r", jobs)[0]
        seconds_r = _timed("ray", text, root / "r", jobs)[0]
        import_ray().shutdown()
    params["cells"] = cells
    rate_p, rate_r = runs / seconds_p, runs / seconds_r
    out.append({"name": "sweep.processes.runs_per_s", "value": rate_p, "unit": "runs/s",
                "params": params})
    out.append({"name": "sweep.ray.runs_per_s", "value": rate_r, "unit": "runs/s",
                "params": params})
    out.append({"name": "sweep.ray_vs_processes", "value": rate_r / rate_p, "unit": "ratio",
                "params": {"goal": f">= {RATIO_GOAL}", "cells": cells,
                           "seconds_per_cell_processes": round(seconds_p * jobs / cells, 3)}})
    out.append({"name": "sweep.ray.startup_s", "value": started + warm_r, "unit": "s",
                "params": {"start": round(started, 2), "warm_up_sweep": round(warm_r, 2)}})
    return out
