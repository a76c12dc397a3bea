"""Hierarchy build: time, peak memory and growth with n (SPEC 5, 6).

Points: ``n`` random functional points with ``m = 6`` actions, directions uniform on the unit
sphere (the normalised ``q`` of SPEC 3) and ``u`` exponential with mean 0.05, in the given order.
The threshold list gives 9-10 levels at every ``n`` measured. Time excludes the first call
(numba compile or cache load), reported apart; peak memory is traced by ``tracemalloc`` (numpy
and numba allocations) in a separate, untimed build. Target: 100,000 points in under 10 s.
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np

from fconcepts.hierarchy import Hierarchy

M = 6
THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2, 1.5)


def random_points(n: int, seed: int = 0, m: int = M) -> tuple[np.ndarray, np.ndarray]:
    """``q`` uniform on the unit sphere, ``u`` exponential(0.05); shapes (n, m)."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, m))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q, rng.exponential(0.05, size=(n, m))


def _time_build(q: np.ndarray, u: np.ndarray, repeats: int) -> tuple[float, Hierarchy]:
    best, h = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        h = Hierarchy.build((q, u), THRESHOLDS)
        best = min(best, time.perf_counter() - t0)
    return best, h


def _peak_memory(q: np.ndarray, u: np.ndarray) -> float:
    tracemalloc.start()
    try:
        Hierarchy.build((q, u), THRESHOLDS)
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def run(quick: bool = False) -> list[dict]:
    """Measure and return benchmark records ``{name, value, unit, params}``."""
    t0 = time.perf_counter()
    Hierarchy.build(random_points(50), THRESHOLDS[:2])  # compile, or load the numba cache
    records = [{"name": "hierarchy.first_call", "value": time.perf_counter() - t0, "unit": "s",
                "params": {"note": "numba compile or cache load"}}]
    sizes = (1_000, 10_000) if quick else (1_000, 10_000, 100_000)
    times = []
    for n in sizes:
        q, u = random_points(n)
        dt, h = _time_build(q, u, 3 if n <= 10_000 else 1)
        times.append(dt)
        params = {"n": n, "m": M, "levels": h.n_levels, "concepts_per_level": h.counts(),
                  "thresholds": list(THRESHOLDS)}
        records.append({"name": f"hierarchy.build_time.n{n}", "value": dt, "unit": "s",
                        "params": params})
        records.append({"name": f"hierarchy.build_peak_memory.n{n}", "value": _peak_memory(q, u),
                        "unit": "MiB", "params": {"n": n, "m": M}})
    slope = float(np.polyfit(np.log(sizes), np.log(times), 1)[0])
    records.append({"name": "hierarchy.build_time_growth_exponent", "value": slope,
                    "unit": "exponent", "params": {"n": list(sizes), "fit": "log t = a log n + b"}})
    return records


if __name__ == "__main__":
    for rec in run(quick=False):
        print(rec)
