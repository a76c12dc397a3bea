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


# ---- windows of episodes ---------------------------------------------------------------------

JUMPSTART_EPISODES = 10  # "the beginning episodes": the jumpstart window, from the first
FINAL_EPISODES = 50  # the final-performance window, up to the last episode
WINDOWS = ("jumpstart", "final")
#: The moving mean's window of the per-run times to threshold (:func:`statistics.first_reach`)
#: and of the difference figure's curves.
SMOOTHING = 10


def episode_window(n_episodes: int, window: str) -> slice:
    """The episodes of a window, clipped to ``n_episodes``.

    Parameters
    ----------
    n_episodes : int
        Episodes per run.
    window : {"jumpstart", "final"}
        The first :data:`JUMPSTART_EPISODES` episodes, or the last :data:`FINAL_EPISODES`
        (the final performance: the on-policy return at the end of the run, where curves have
        not necessarily converged, so never called an asymptote).

    Returns
    -------
    slice
        ``slice(0, j)`` or ``slice(n_episodes - a, n_episodes)`` (at most all episodes).
    """
    require(window in WINDOWS, f"window must be one of {WINDOWS}, got {window!r}")
    if window == "jumpstart":
        return slice(0, min(JUMPSTART_EPISODES, n_episodes))
    return slice(n_episodes - min(FINAL_EPISODES, n_episodes), n_episodes)


def window_mean(x: np.ndarray, window: str) -> np.ndarray:
    """Each run's mean over a window of episodes (see :func:`episode_window`).

    Parameters
    ----------
    x : ndarray of shape (n_runs, n_episodes)
        Per-run values, one row a run.
    window : {"jumpstart", "final"}
        Which window.

    Returns
    -------
    ndarray of shape (n_runs,)
    """
    x = np.asarray(x)
    return x[:, episode_window(x.shape[1], window)].mean(axis=1)


# ---- rows of metrics.csv ---------------------------------------------------------------------

@dataclass(frozen=True)
class Metric:
    """One row of ``metrics.csv``.

    A metric that was not measured (a difference against a baseline that did not run in the
    same paired runs) has ``value``, ``ci_low``, ``ci_high`` and ``p_value`` None: it is
    written as empty cells and shown as "not measured", never as 0 (:func:`not_measured`).
    A time never reached is +inf (written ``inf``, shown "not reached"). ``p_holm`` is the
    p-value after Holm's correction over the conditions of the table (one family per metric);
    ``ci_method`` says how the interval was made (:mod:`fconcepts.statistics`).
    """

    case: str
    condition: str
    metric: str
    value: float | None
    ci_low: float | None
    ci_high: float | None
    p_value: float | None
    p_holm: float | None = None
    ci_method: str = ""

    @property
    def measured(self) -> bool:
        """Whether the metric was measured (see :func:`not_measured`)."""
        return self.value is not None


def not_measured(case: str, condition: str, metric: str) -> Metric:
    """The row of a metric that could not be measured: no value, no interval, no p-value."""
    return Metric(case, condition, metric, None, None, None, None)


def level_name(level: float) -> str:
    """``0.5`` -> ``"50"``, as the time metrics are named."""
    return str(int(round(level * 100)))


def single_curve_times(curves: dict[str, np.ndarray], baseline: str, levels: Sequence[float],
                       resampling) -> dict[str, list]:
    """The SPEC 8 single-curve episodes to x % of max, with intervals that contain them.

    The statistic is the whole procedure: the levels ``R0 + x (Rmax - R0)`` of the baseline's
    run-mean curve, then the first episode where the condition's run-mean curve reaches each;
    each resample recomputes both from its runs (the same statistic), never reached = +inf.
    The percentile interval of a first crossing can miss the point estimate (a curve that
    hovers near the level crosses it earlier in most resamples); it is then widened to the
    point and its method says so, since the figure is unstable there.

    Returns
    -------
    estimates : dict of condition to a list (one per level) of
        :class:`fconcepts.statistics.Estimate`
    replicates : dict of condition to ndarray of shape (n_boot, n_levels)
        The figure in each resample (paired across conditions: the same resamples).
    """
    from fconcepts.statistics import PERCENTILE, Estimate

    w = resampling.weights()  # (n_boot, n_runs) multiplicities of the resamples
    base = np.asarray(curves[baseline], dtype=float)
    base_boot = w @ base / base.shape[0]
    r0, rmax = base_boot[:, 0], base_boot.max(axis=1)
    lev = np.asarray(levels, dtype=float)
    targets_boot = r0[:, None] + lev[None, :] * (rmax - r0)[:, None]  # (n_boot, n_levels)
    targets = reward_levels(base.mean(axis=0), levels)
    out, reps = {}, {}
    for name, x in curves.items():
        x = np.asarray(x, dtype=float)
        point = _first_crossing(x.mean(axis=0)[None, :], targets[None, :])[0]
        boot = reps[name] = _first_crossing(w @ x / x.shape[0], targets_boot)
        row = []
        for li in range(len(lev)):
            lo, hi = np.quantile(boot[:, li], [0.025, 0.975], method="inverted_cdf")
            method = PERCENTILE
            if not lo <= point[li] <= hi:
                lo, hi = min(lo, point[li]), max(hi, point[li])
                method = (f"{PERCENTILE}, widened to the point estimate (the first crossing "
                          "is unstable here)")
            row.append(Estimate(float(point[li]), float(lo), float(hi), method))
        out[name] = row
    return out, reps


def _first_crossing(curves: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Per row of ``curves`` (k, n_episodes) and its targets (k, n_levels): the first episode
    (1-based) at or above each target, +inf where never."""
    hit = curves[:, None, :] >= targets[:, :, None]  # (k, n_levels, n_episodes)
    first = hit.argmax(axis=2) + 1.0
    return np.where(hit.any(axis=2), first, np.inf)
