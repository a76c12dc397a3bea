"""Censored times (used by :mod:`fconcepts.statistics`): the Kaplan-Meier survival estimate
and its median, vectorised over resamples, and each run's first episode at a reward level (its
time to threshold, censored at the last episode when never reached; SPEC 8).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fconcepts.errors import require

Statistic = Callable[[np.ndarray], np.ndarray]


def kaplan_meier(times: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Kaplan-Meier estimate of the survival function S(t) = P(T > t).

    Parameters
    ----------
    times : ndarray of shape (n,)
        Each run's time: when the event happened, or when it was censored.
    observed : ndarray of shape (n,), bool
        Whether the event happened (False: censored, the run ended without it).

    Returns
    -------
    event_times, survival : ndarray
        The distinct event times and S just after each. At a time where events and censorings
        coincide, the events come first (the censored runs were at risk).
    """
    t = np.asarray(times, dtype=float)
    e = np.asarray(observed, dtype=bool)
    require(t.shape == e.shape and t.ndim == 1, "times and observed must be 1-d, equal length")
    ev = np.unique(t[e])
    at_risk = np.array([np.count_nonzero(t >= u) for u in ev], dtype=float)
    deaths = np.array([np.count_nonzero((t == u) & e) for u in ev], dtype=float)
    return ev, np.cumprod(1.0 - deaths / np.maximum(at_risk, 1.0))


def km_median(times: np.ndarray, observed: np.ndarray) -> float:
    """The Kaplan-Meier median: the first event time where S(t) <= 1/2; +inf when S stays
    above 1/2 (fewer than half the runs reached the event before being censored)."""
    ev, s = kaplan_meier(times, observed)
    hit = np.flatnonzero(s <= 0.5 + _TOL)
    return float(ev[hit[0]]) if hit.size else float("inf")


_TOL = 1e-12  # S(t) = 1/2 exactly must count as reached, whatever the rounding of the product


def km_median_of(times: np.ndarray, observed: np.ndarray) -> Statistic:
    """The statistic "Kaplan-Meier median of the resampled runs", vectorised over resamples.

    When every censoring comes at or after every event (runs censored only at the end of the
    episodes), S(t) is the empirical survival up to the last event and the median is the
    ceil(n/2)-th smallest event time (+inf with fewer events): computed so. Otherwise each
    resample's runs are sorted by time, events before censorings at equal times; the
    survival after the j-th of n sorted runs is the product of (n - i - 1) / (n - i) over the
    events i <= j (tied events multiply to 1 - d / r, as in :func:`kaplan_meier`), and the
    median is the time where it first falls to 1/2.
    """
    t = np.asarray(times, dtype=float)
    e = np.asarray(observed, dtype=bool)
    require(t.shape == e.shape and t.ndim == 1, "times and observed must be 1-d, equal length")

    end_only = bool(e.all() or not e.any() or t[~e].min() >= t[e].max())

    def stat(idx: np.ndarray) -> np.ndarray:
        idx = np.atleast_2d(idx)
        n = idx.shape[1]
        if end_only:  # censored only after every event: the ceil(n/2)-th smallest event time
            k = (n + 1) // 2
            return np.partition(np.where(e[idx], t[idx], np.inf), k - 1, axis=1)[:, k - 1]
        tt, ee = t[idx], e[idx]
        order = np.lexsort((~ee, tt), axis=1)  # by time, then events first
        tt = np.take_along_axis(tt, order, axis=1)
        ee = np.take_along_axis(ee, order, axis=1)
        at_risk = n - np.arange(n, dtype=float)
        surv = np.cumprod(np.where(ee, (at_risk - 1.0) / at_risk, 1.0), axis=1)
        below = surv <= 0.5 + _TOL
        first = below.argmax(axis=1)
        return np.where(below.any(axis=1), tt[np.arange(idx.shape[0]), first], np.inf)

    return stat


def first_reach(x: np.ndarray, level: float, window: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Per run: the first episode (1-based) where its moving mean return reaches ``level``.

    Parameters
    ----------
    x : ndarray of shape (n_runs, n_episodes)
        Per-run returns.
    level : float
        The reward level (SPEC 8: ``R0 + x (Rmax - R0)`` of the baseline's run-mean curve).
    window : int
        The moving mean's window: at episode t the mean of episodes max(1, t - window + 1)
        ... t (fewer at the start), so that one lucky episode does not count as reaching it.

    Returns
    -------
    times : ndarray of shape (n_runs,), float
        The episode, or ``n_episodes`` for a run that never reaches it (censored there).
    observed : ndarray of shape (n_runs,), bool
        False for a censored run.
    """
    x = np.asarray(x, dtype=float)
    require(x.ndim == 2 and window >= 1, "x must be (n_runs, n_episodes) and window >= 1")
    c = np.cumsum(x, axis=1)
    lagged = np.concatenate([np.zeros((x.shape[0], window)), c[:, :-window]], axis=1) \
        if window < x.shape[1] else np.zeros_like(c)
    lagged = lagged[:, :x.shape[1]]
    count = np.minimum(np.arange(1, x.shape[1] + 1), window)
    smooth = (c - lagged) / count
    hit = smooth >= level
    observed = hit.any(axis=1)
    times = np.where(observed, hit.argmax(axis=1) + 1, x.shape[1]).astype(float)
    return times, observed
