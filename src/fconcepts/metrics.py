"""Reducers over learning curves: confidence bands, episodes to reach x % of max (SPEC 8),
and paired comparisons between conditions.

Every function takes per-run results as arrays of shape (n_runs, n_episodes), one row a run, the
shape the runner produces for each condition.
"""

from __future__ import annotations

import warnings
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


# ---- transfer metrics (Taylor and Stone 2009), with bootstrap intervals over runs -----------

JUMPSTART_EPISODES = 10  # "the beginning episodes": the jumpstart window, from the first
ASYMPTOTE_EPISODES = 50  # the asymptote window, up to the last episode
WINDOWS = ("jumpstart", "asymptote")


def episode_window(n_episodes: int, window: str) -> slice:
    """The episodes of a window, clipped to ``n_episodes``.

    Parameters
    ----------
    n_episodes : int
        Episodes per run.
    window : {"jumpstart", "asymptote"}
        The first :data:`JUMPSTART_EPISODES` episodes, or the last :data:`ASYMPTOTE_EPISODES`.

    Returns
    -------
    slice
        ``slice(0, j)`` or ``slice(n_episodes - a, n_episodes)`` (at most all episodes).
    """
    require(window in WINDOWS, f"window must be one of {WINDOWS}, got {window!r}")
    if window == "jumpstart":
        return slice(0, min(JUMPSTART_EPISODES, n_episodes))
    return slice(n_episodes - min(ASYMPTOTE_EPISODES, n_episodes), n_episodes)


def window_mean(x: np.ndarray, window: str) -> np.ndarray:
    """Each run's mean over a window of episodes (see :func:`episode_window`).

    Parameters
    ----------
    x : ndarray of shape (n_runs, n_episodes)
        Per-run values, one row a run.
    window : {"jumpstart", "asymptote"}
        Which window.

    Returns
    -------
    ndarray of shape (n_runs,)
    """
    x = np.asarray(x)
    return x[:, episode_window(x.shape[1], window)].mean(axis=1)


def bootstrap_ci(data: np.ndarray, statistic, n_resamples: int = 2000, seed: int = 0,
                 confidence: float = 0.95, method: str = "BCa") -> tuple[float, float]:
    """Bootstrap interval of ``statistic`` over the runs (rows) of ``data`` (scipy).

    ``statistic`` takes an array of run indices (a resample) and returns a number; every
    condition is resampled with the same indices, so paired comparisons stay paired.
    """
    from scipy import stats  # slow to import; only the comparison needs it

    n = data.shape[0] if hasattr(data, "shape") else len(data)
    idx = np.arange(n)
    values = np.asarray([statistic(idx)], dtype=float)
    if n < 2:
        return float(values[0]), float(values[0])
    with warnings.catch_warnings():  # a constant statistic (e.g. the baseline against itself)
        warnings.simplefilter("ignore")
        res = stats.bootstrap((idx,), statistic, vectorized=False, paired=True,
                              n_resamples=n_resamples, confidence_level=confidence,
                              method=method, rng=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (np.isfinite(lo) and np.isfinite(hi)):  # degenerate (constant) statistic
        return float(values[0]), float(values[0])
    return lo, hi


def bootstrap_mean_ci(x: np.ndarray, n_resamples: int = 2000, seed: int = 0,
                      confidence: float = 0.95) -> tuple[float, float]:
    """BCa bootstrap interval of the mean of ``x`` (one value per run)."""
    x = np.asarray(x, dtype=float)
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    return bootstrap_ci(x, lambda i: x[i].mean(), n_resamples, seed, confidence)


@dataclass(frozen=True)
class Metric:
    """One row of ``metrics.csv``.

    A metric that was not measured (a difference against a baseline that did not run in the
    same paired runs) has ``value``, ``ci_low``, ``ci_high`` and ``p_value`` None: it is
    written as empty cells and shown as "not measured", never as 0 (:func:`not_measured`).
    """

    case: str
    condition: str
    metric: str
    value: float | None
    ci_low: float | None
    ci_high: float | None
    p_value: float | None

    @property
    def measured(self) -> bool:
        """Whether the metric was measured (see :func:`not_measured`)."""
        return self.value is not None


def not_measured(case: str, condition: str, metric: str) -> Metric:
    """The row of a metric that could not be measured: no value, no interval, no p-value."""
    return Metric(case, condition, metric, None, None, None, None)


def baseline_metrics(levels: Sequence[float] = PAPER_LEVELS) -> tuple[str, ...]:
    """The metrics of :func:`transfer_metrics` that exist only against the baseline: the
    jumpstart and the transfer ratio (differences from it) and the episodes to x % of max
    (whose levels are fractions of its curve)."""
    return ("jumpstart", "transfer_ratio", *(f"time_to_{int(round(lev * 100))}"
                                             for lev in levels))


def _bootstrap_p(diffs: np.ndarray) -> float:
    """Two-sided bootstrap p-value of a difference being 0, from its resampled values."""
    n = diffs.size
    below = (np.count_nonzero(diffs <= 0) + 1) / (n + 1)
    above = (np.count_nonzero(diffs >= 0) + 1) / (n + 1)
    return float(min(1.0, 2 * min(below, above)))


def transfer_metrics(case: str, returns: dict[str, np.ndarray],
                     advice: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                     greedy: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                     baseline: str = "none", control: str = "shuffled",
                     levels: Sequence[float] = PAPER_LEVELS, n_resamples: int = 1000,
                     seed: int = 0) -> list[Metric]:
    """The field's transfer metrics of every condition against ``baseline``.

    Parameters
    ----------
    case : str
        Case name written in every row.
    returns : dict of str to ndarray of shape (n_runs, n_episodes)
        Per-run episode returns of each condition, paired by run (all of one shape).
    advice : dict of str to (ndarray, ndarray) of shape (n_runs,), optional
        Advised steps and advised steps with an optimal advised best action, per run.
    greedy : dict of str to (ndarray, ndarray) of shape (n_runs,), optional
        Mean return and success rate of roll-outs of each run's final greedy policy.
    baseline, control : str
        The reference condition of the tests, and the control of the advice quality.
    levels : sequence of float
        The x % of max levels of the time-to-threshold metrics (SPEC 8).
    n_resamples : int
        Bootstrap resamples.
    seed : int
        Seed of the resampling.

    Returns
    -------
    list of Metric
        ``jumpstart`` (mean return over the first 10 episodes, minus the baseline's),
        ``asymptotic`` (mean return of the last 50), ``total_reward`` (area under the curve:
        the mean over runs of the summed returns), ``transfer_ratio`` ((A - A_base) / A_base
        with A the area between the run-mean curve and the floor ``min`` of the baseline's
        run-mean curve, so that areas are positive however negative the rewards),
        ``time_to_40`` ... (the SPEC 8 single-curve figure, 0 =
        never) and ``advice_quality`` (share of advised steps whose advised best action is
        optimal); with ``greedy``, ``final_greedy`` and ``final_greedy_success`` (the final
        greedy policy's mean return and success rate). Intervals are bootstrap 95 % intervals
        over runs (BCa for means, percentile for the curve figures); p-values are paired
        t-tests against the baseline for the per-run means, paired bootstrap for the curve
        figures, and a paired t-test against ``control`` for the advice quality.
        Without ``baseline`` among ``returns`` the metrics against it
        (:func:`baseline_metrics`) are rows that were not measured (:func:`not_measured`),
        never 0, and the other metrics carry no p-value.
    """
    shapes = {np.shape(x) for x in returns.values()}
    require(len(returns) >= 1 and len(shapes) == 1 and len(next(iter(shapes))) == 2,
            "returns must be paired runs: one array of shape (n_runs, n_episodes) per "
            f"condition, all of one shape, got {sorted(shapes)}")
    rows: list[Metric] = []
    if baseline not in returns:  # no difference against a baseline that did not run
        for name, x in returns.items():
            rows.append(not_measured(case, name, "jumpstart"))
            for metric, values in (("asymptotic", window_mean(x, "asymptote")),
                                   ("total_reward", x.sum(axis=1))):
                lo, hi = bootstrap_mean_ci(values, n_resamples, seed)
                rows.append(Metric(case, name, metric, float(values.mean()), lo, hi, None))
            rows += [not_measured(case, name, m) for m in baseline_metrics(levels)[1:]]
        return rows + _own_metrics(case, greedy, advice, baseline, control, n_resamples, seed)
    base = returns[baseline]
    n_ep = base.shape[1]
    base_first, base_last = window_mean(base, "jumpstart"), window_mean(base, "asymptote")
    targets = reward_levels(base.mean(axis=0), levels)
    base_area = base.sum(axis=1)
    floor_area = base.mean(axis=0).min() * n_ep  # the transfer ratio's floor, fixed
    rng = np.random.default_rng(seed)
    boot_idx = rng.integers(0, base.shape[0], size=(n_resamples, base.shape[0]))

    def curve_figure(x, idx):
        e = episodes_to_reach(x[idx].mean(axis=0), targets).astype(float)
        e[e == 0] = n_ep + 1
        return e

    base_boot = np.array([curve_figure(base, i) for i in boot_idx])
    for name, x in returns.items():
        x_first = window_mean(x, "jumpstart")
        first = x_first - base_first
        last = window_mean(x, "asymptote")
        area = x.sum(axis=1)
        is_base = name == baseline
        p_first = None if is_base else paired_difference(x_first, base_first).p_value
        p_last = None if is_base else paired_difference(last, base_last).p_value
        p_area = None if is_base else paired_difference(area, base_area).p_value
        for metric, values, p in (("jumpstart", first, p_first), ("asymptotic", last, p_last),
                                  ("total_reward", area, p_area)):
            lo, hi = bootstrap_mean_ci(values, n_resamples, seed)
            rows.append(Metric(case, name, metric, float(values.mean()), lo, hi, p))
        def ratio_of(i, area=area):
            above = base_area[i].mean() - floor_area
            return (area[i].mean() - base_area[i].mean()) / (above if above > 0 else np.nan)

        ratio = ratio_of(np.arange(area.size))
        lo, hi = bootstrap_ci(area, ratio_of, n_resamples, seed)
        rows.append(Metric(case, name, "transfer_ratio", float(ratio), lo, hi, p_area))
        point = episodes_to_reach(x.mean(axis=0), targets)
        boot = np.array([curve_figure(x, i) for i in boot_idx])
        lo_q, hi_q = np.quantile(boot, [0.025, 0.975], axis=0, method="inverted_cdf")
        for li, lev in enumerate(levels):
            p = None if is_base else _bootstrap_p(boot[:, li] - base_boot[:, li])
            rows.append(Metric(case, name, f"time_to_{int(round(lev * 100))}",
                               float(point[li]), float(0 if lo_q[li] > n_ep else lo_q[li]),
                               float(0 if hi_q[li] > n_ep else hi_q[li]), p))
    return rows + _own_metrics(case, greedy, advice, baseline, control, n_resamples, seed)


def _own_metrics(case: str, greedy: dict | None, advice: dict | None, baseline: str,
                 control: str, n_resamples: int, seed: int) -> list[Metric]:
    """The final greedy policy's metrics (tested against the baseline when it ran) and the
    advice quality (tested against the control), rows of :func:`transfer_metrics`."""
    rows: list[Metric] = []
    for name, pair in (greedy or {}).items():
        for k, metric in enumerate(("final_greedy", "final_greedy_success")):
            values = pair[k]
            p = None if name == baseline or baseline not in greedy else \
                paired_difference(values, greedy[baseline][k]).p_value
            lo, hi = bootstrap_mean_ci(values, n_resamples, seed)
            rows.append(Metric(case, name, metric, float(values.mean()), lo, hi, p))
    for name, (adv, good) in (advice or {}).items():
        if adv.sum() == 0:
            continue
        quality = good.sum() / adv.sum()
        lo, hi = bootstrap_ci(adv, lambda i, adv=adv, good=good:
                              good[i].sum() / max(adv[i].sum(), 1), n_resamples, seed)
        p = None
        if control in (advice or {}) and name != control:
            per_run = good / np.maximum(adv, 1)
            c_adv, c_good = advice[control]
            p = paired_difference(per_run, c_good / np.maximum(c_adv, 1)).p_value
        rows.append(Metric(case, name, "advice_quality", float(quality), lo, hi, p))
    return rows
