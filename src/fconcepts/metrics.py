"""Reducers over learning curves: confidence bands, episodes to reach x % of max (SPEC 8),
and paired comparisons between conditions.

Every function takes per-run results as arrays of shape (n_runs, n_episodes), one row a run, the
shape the runner produces for each condition.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special  # scipy.stats costs a second to import; special has t

from fconcepts.errors import require

PAPER_LEVELS = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def t_quantile(p: float, df: int) -> float:
    """Quantile ``p`` of Student's t with ``df`` degrees of freedom."""
    return float(special.stdtrit(df, p))


def mean_band(x: np.ndarray, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """Run-mean curve with a Student-t confidence band per episode.

    Parameters
    ----------
    x : ndarray of shape (n_runs, n_episodes)
        Per-run values, one row a run.
    confidence : float
        Coverage of the band.

    Returns
    -------
    mean, low, high : ndarray of shape (n_episodes,)
    """
    x = np.asarray(x, dtype=float)
    require(x.ndim == 2 and x.shape[0] >= 1, f"curves must be (n_runs, n_episodes), got {x.shape}")
    mean = x.mean(axis=0)
    if x.shape[0] < 2:
        return mean, mean.copy(), mean.copy()
    half = t_quantile(0.5 + confidence / 2, x.shape[0] - 1) * x.std(axis=0, ddof=1) \
        / np.sqrt(x.shape[0])
    return mean, mean - half, mean + half


def reward_levels(baseline_curve: np.ndarray,
                  levels: Sequence[float] = PAPER_LEVELS) -> np.ndarray:
    """The reward each fraction of ``levels`` stands for: ``R0 + x (Rmax - R0)`` (SPEC 8).

    ``R0`` is the first value and ``Rmax`` the maximum of the no-transfer run-mean curve.
    """
    c = np.asarray(baseline_curve, dtype=float)
    r0, rmax = c[0], c.max()
    return r0 + np.asarray(levels, dtype=float) * (rmax - r0)


def episodes_to_reach(curve: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """First episode (1-based) where ``curve`` reaches each target; 0 where it never does.

    Parameters
    ----------
    curve : ndarray of shape (n_episodes,)
        A learning curve.
    targets : ndarray of shape (n_levels,)
        Reward levels to reach.

    Returns
    -------
    ndarray of shape (n_levels,), int64
    """
    c = np.asarray(curve, dtype=float)
    out = np.zeros(len(targets), dtype=np.int64)
    for i, t in enumerate(np.asarray(targets, dtype=float)):
        hit = np.flatnonzero(c >= t)
        out[i] = hit[0] + 1 if hit.size else 0
    return out


@dataclass(frozen=True)
class ThresholdTable:
    """Episodes to reach x % of max, per condition, with bootstrap intervals over runs.

    ``episodes[c]`` is the single-curve figure (SPEC 8) of condition ``c``; ``low[c]`` and
    ``high[c]`` the percentile interval of the same figure over bootstrap resamples of runs
    (0 = never reached within the episodes).
    """

    levels: tuple[float, ...]
    targets: np.ndarray
    episodes: dict[str, np.ndarray]
    low: dict[str, np.ndarray]
    high: dict[str, np.ndarray]


def threshold_table(curves: dict[str, np.ndarray], baseline: str = "none",
                    levels: Sequence[float] = PAPER_LEVELS, n_boot: int = 1000,
                    seed: int = 0, confidence: float = 0.95) -> ThresholdTable:
    """Tables 1 and 2 of the paper: episodes to reach each level of max reward (SPEC 8).

    The reward levels come from the full baseline curve and are the same for every condition
    and every resample. Resamples draw runs with replacement; for paired conditions (same seed
    per run) the same run indices are drawn for every condition.
    """
    require(baseline in curves, f"baseline condition {baseline!r} is missing")
    targets = reward_levels(curves[baseline].mean(axis=0), levels)
    n_runs = next(iter(curves.values())).shape[0]
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_runs, size=(n_boot, n_runs))
    episodes, low, high = {}, {}, {}
    alpha = (1 - confidence) / 2
    for name, x in curves.items():
        episodes[name] = episodes_to_reach(x.mean(axis=0), targets)
        n_ep = x.shape[1]
        boot = np.empty((n_boot, len(targets)))
        for b in range(n_boot):
            e = episodes_to_reach(x[idx[b]].mean(axis=0), targets).astype(float)
            e[e == 0] = n_ep + 1  # never reached: beyond the last episode
            boot[b] = e
        lo, hi = np.quantile(boot, [alpha, 1 - alpha], axis=0, method="inverted_cdf")
        low[name] = np.where(lo > n_ep, 0, lo).astype(np.int64)
        high[name] = np.where(hi > n_ep, 0, hi).astype(np.int64)
    return ThresholdTable(tuple(levels), targets, episodes, low, high)


@dataclass(frozen=True)
class PairedDifference:
    """Mean of ``a - b`` over runs (paired by run) with its t interval and p-value."""

    mean_a: float
    mean_b: float
    diff: float
    low: float
    high: float
    p_value: float
    n: int


def paired_difference(a: np.ndarray, b: np.ndarray,
                      confidence: float = 0.95) -> PairedDifference:
    """Paired comparison of per-run values (e.g. each run's mean return over episodes 1-10).

    The paired t-test fits: run k of both conditions shares a seed, the per-run means over
    several episodes are close to normal for hundreds of runs, and pairing removes the
    between-run variance that both conditions share.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    require(a.shape == b.shape and a.ndim == 1, "paired values must be 1-d of equal length")
    d = a - b
    n = d.size
    if n < 2 or np.all(d == d[0]):
        return PairedDifference(a.mean(), b.mean(), d.mean(), d.mean(), d.mean(),
                                1.0 if np.all(d == 0) else 0.0, n)
    se = d.std(ddof=1) / np.sqrt(n)
    half = t_quantile(0.5 + confidence / 2, n - 1) * se
    p = float(2.0 * special.stdtr(n - 1, -abs(d.mean() / se)))  # two-sided paired t-test
    return PairedDifference(float(a.mean()), float(b.mean()), float(d.mean()),
                            float(d.mean() - half), float(d.mean() + half), p, n)
