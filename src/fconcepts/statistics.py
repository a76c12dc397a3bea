"""Paired statistics over runs: one resampling per table, BCa intervals with a stated fall-back,
nested resampling over sources, the probability of improvement, non-inferiority, Holm's
correction and censored times (Kaplan-Meier).

Everything here is plain numpy (and ``scipy.special`` for the normal and t distributions), so
that each procedure can be checked by hand.

Run k of every condition shares its seed, so conditions are compared run by run. A
:class:`Resampling` draws the resampled run indices once, and every statistic of a table (each
condition, each metric, each difference) is evaluated on those same indices: the intervals of
a table come from one resampling of its runs, and a difference's interval is that of the
paired difference. When the runs come from several sources (or maps), the resampling is
nested: sources with replacement, then runs with replacement within each drawn source, so that
the interval covers the spread between sources as well as between runs. The censored times
(Kaplan-Meier) are in :mod:`fconcepts.survival`, imported here.

A statistic is a function of an index matrix ``I`` of shape (k, n) (each row a resample of the
n runs) returning the k values: for a mean of per-run values ``v``, ``lambda I: v[I].mean(1)``
(:func:`mean_of`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special

from fconcepts.errors import require
from fconcepts.survival import Statistic, first_reach, kaplan_meier, km_median, km_median_of

__all__ = ["BCA", "NESTED", "PERCENTILE", "Estimate", "Resampling", "Statistic", "bootstrap_p",
           "first_reach", "format_p", "holm", "improvement_indicator", "kaplan_meier",
           "km_median", "km_median_of", "mean_of", "t_lower_bound", "t_p_value"]

#: Interval methods, as the tables name them.
BCA = "BCa"
PERCENTILE = "percentile"
NESTED = "percentile, nested (sources, then runs)"


def mean_of(values: np.ndarray) -> Statistic:
    """The statistic "mean of ``values`` over the resampled runs"."""
    v = np.asarray(values, dtype=float)
    return lambda idx: v[idx].mean(axis=-1)


@dataclass(frozen=True)
class Estimate:
    """A statistic's value on all runs with its interval and how the interval was made.

    ``method`` is :data:`BCA`, :data:`PERCENTILE` followed by why BCa was not used (e.g.
    "percentile (BCa undefined: every resample gives the same value)"), or :data:`NESTED`.
    """

    value: float
    low: float
    high: float
    method: str

    def contains(self, x: float) -> bool:
        return self.low <= x <= self.high


class Resampling:
    """One bootstrap resampling of paired runs, shared by every statistic of a table.

    Parameters
    ----------
    n_runs : int
        Runs per condition (all conditions paired run by run).
    n_boot : int
        Resamples.
    seed : int or SeedSequence
        Seed of the resampling.
    groups : ndarray of shape (n_runs,), optional
        The source (or map) of each run. With two or more groups the resampling is nested:
        each resample draws as many groups as there are, with replacement, and within each
        drawn group as many of its runs as it has, with replacement. Every group must hold the
        same number of runs (the protocol runs the same runs for every source), so that each
        resample has ``n_runs`` indices.
    """

    def __init__(self, n_runs: int, n_boot: int = 2000, seed=0,
                 groups: np.ndarray | None = None) -> None:
        require(n_runs >= 1 and n_boot >= 1, "a resampling needs at least one run and one "
                                              f"resample, got {n_runs} runs, {n_boot} resamples")
        rng = np.random.default_rng(seed)
        self.n_runs, self.n_boot = int(n_runs), int(n_boot)
        members = _groups(groups, n_runs)
        self.nested = len(members) >= 2
        if not self.nested:
            self.idx = rng.integers(0, n_runs, size=(n_boot, n_runs))
        else:
            g, size = len(members), len(members[0])
            table = np.array(members)  # (groups, runs per group)
            drawn = rng.integers(0, g, size=(n_boot, g))
            within = rng.integers(0, size, size=(n_boot, g, size))
            self.idx = table[drawn[:, :, None], within].reshape(n_boot, g * size)
        self._all = np.arange(n_runs)[None, :]

    def weights(self) -> np.ndarray:
        """How often each run appears in each resample, shape (n_boot, n_runs): a resampled
        mean curve is ``weights() @ x / n_runs``."""
        if not hasattr(self, "_weights"):
            w = np.zeros((self.n_boot, self.n_runs))
            np.add.at(w, (np.arange(self.n_boot)[:, None], self.idx), 1.0)
            self._weights = w
        return self._weights

    def value(self, stat: Statistic) -> float:
        """The statistic on all runs."""
        return float(np.asarray(stat(self._all)).reshape(-1)[0])

    def replicates(self, stat: Statistic) -> np.ndarray:
        """The statistic on every resample, shape (n_boot,)."""
        return np.asarray(stat(self.idx), dtype=float).reshape(self.n_boot)

    def estimate(self, stat: Statistic, confidence: float = 0.95, bca: bool = True
                 ) -> Estimate:
        """The statistic with its two-sided interval of coverage ``confidence``.

        BCa (Efron 1987) unless ``bca`` is False or the resampling is nested (then the
        percentile interval of the nested resamples). Where BCa is undefined (every resample
        or every jackknife value equal, or the bias correction infinite because no resample
        lies on one side of the estimate) the percentile interval is returned and ``method``
        says so and why; it is never silently narrowed to a point.
        """
        return self._interval(stat, (1 - confidence) / 2, (1 + confidence) / 2, bca)

    def lower_bound(self, stat: Statistic, confidence: float = 0.95, bca: bool = True
                    ) -> Estimate:
        """One-sided bound: ``low`` is the lower ``confidence`` bound, ``high`` is +inf."""
        e = self._interval(stat, 1 - confidence, 1 - confidence, bca)
        return Estimate(e.value, e.low, np.inf, e.method)

    def percentile(self, theta: float, boot: np.ndarray, confidence: float = 0.95) -> Estimate:
        """The percentile interval of given replicates (of :meth:`replicates`), for a
        statistic whose replicates are reused (e.g. paired with another's)."""
        return self._from(theta, np.asarray(boot, dtype=float), (1 - confidence) / 2,
                          (1 + confidence) / 2, None)

    def _interval(self, stat: Statistic, q_low: float, q_high: float, bca: bool) -> Estimate:
        return self._from(self.value(stat), self.replicates(stat), q_low, q_high,
                          stat if bca else None)

    def _from(self, theta: float, boot: np.ndarray, q_low: float, q_high: float,
              stat: Statistic | None) -> Estimate:
        """The interval from replicates: BCa when ``stat`` is given (for its jackknife)."""
        bca = stat is not None
        undefined = int(np.count_nonzero(np.isnan(boot)))
        if undefined:
            why = f"{undefined} of {boot.size} resamples undefined, left out"
            return Estimate(theta, *_percentile(boot, q_low, q_high), f"{PERCENTILE} ({why})")
        if self.nested:
            return Estimate(theta, *_percentile(boot, q_low, q_high), NESTED)
        if not bca:
            return Estimate(theta, *_percentile(boot, q_low, q_high), PERCENTILE)
        if not np.all(np.isfinite(boot)) or not np.isfinite(theta):
            return Estimate(theta, *_percentile(boot, q_low, q_high),
                            f"{PERCENTILE} (BCa undefined: infinite values)")
        quantiles, why = _bca_levels(theta, boot, lambda: self._jackknife(stat), (q_low, q_high))
        if quantiles is None:
            return Estimate(theta, *_percentile(boot, q_low, q_high),
                            f"{PERCENTILE} (BCa undefined: {why})")
        return Estimate(theta, *_percentile(boot, *quantiles), BCA)

    def _jackknife(self, stat: Statistic) -> np.ndarray:
        n = self.n_runs
        if n < 2:
            return np.zeros(0)
        j = np.arange(n - 1)[None, :]
        keep = j + (j >= np.arange(n)[:, None])  # row i: every run but i (n - 1 indices)
        return np.asarray(stat(keep), dtype=float).reshape(n)


def _groups(groups, n_runs: int) -> list[np.ndarray]:
    if groups is None:
        return [np.arange(n_runs)]
    g = np.asarray(groups)
    require(g.shape == (n_runs,), f"groups must give one group per run ({n_runs}), "
                                  f"got shape {g.shape}")
    members = [np.flatnonzero(g == k) for k in dict.fromkeys(g.tolist())]
    sizes = {m.size for m in members}
    require(len(sizes) == 1, "a nested resampling needs the same number of runs in every "
                             f"group (source), got {sorted(sizes)}")
    return members


def _percentile(boot: np.ndarray, q_low: float, q_high: float) -> tuple[float, float]:
    """Percentile interval; resamples whose statistic is undefined (nan) are left out, and
    +-inf (e.g. a time never reached) are kept as such."""
    b = boot[~np.isnan(boot)]
    if b.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.quantile(b, [q_low, q_high], method="inverted_cdf")
    return float(lo), float(hi)


def _bca_levels(theta: float, boot: np.ndarray, jackknife: Callable[[], np.ndarray],
                levels: tuple[float, float]) -> tuple[tuple[float, float] | None, str]:
    """The BCa-adjusted quantile levels, or None and why BCa is undefined.

    The bias correction is z0 = Phi^-1 of the share of resamples below the estimate (ties
    count one half); the acceleration comes from the jackknife values (computed only when the
    bias correction is finite).
    """
    if np.all(boot == boot[0]):
        return None, "every resample gives the same value"
    share = (np.count_nonzero(boot < theta) + 0.5 * np.count_nonzero(boot == theta)) / boot.size
    if share <= 0.0 or share >= 1.0:
        return None, "no resample lies on one side of the estimate"
    jack = jackknife()
    if jack.size < 2 or np.all(jack == jack[0]):
        return None, "every jackknife value is the same"
    z0 = special.ndtri(share)
    d = jack.mean() - jack
    accel = (d ** 3).sum() / (6.0 * ((d ** 2).sum()) ** 1.5)
    out = []
    for q in levels:
        z = special.ndtri(q)
        denom = 1.0 - accel * (z0 + z)
        if not denom > 0.0:
            return None, "the acceleration is too large for this level"
        out.append(float(special.ndtr(z0 + (z0 + z) / denom)))
    return (out[0], out[1]), ""


# ---- effect sizes and tests -----------------------------------------------------------------

def improvement_indicator(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per run: 1 where ``a`` beats ``b``, 0.5 where they tie, 0 where it loses; its mean is
    the paired probability of improvement (after rliable's P(X > Y), paired by run)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.where(a > b, 1.0, np.where(a == b, 0.5, 0.0))


def t_p_value(d: np.ndarray, null: float = 0.0, side: str = "two-sided") -> float:
    """The paired t-test's p-value of per-run differences ``d`` against mean ``null``.

    ``side``: "two-sided", or "greater" (H1: mean > null, for non-inferiority with
    ``null = -margin``). Differences all equal: 0 or 1 (or 0.5 when equal to ``null``).
    """
    d = np.asarray(d, dtype=float)
    require(side in ("two-sided", "greater"), f"side must be two-sided or greater, got {side!r}")
    n = d.size
    gap = d.mean() - null if n else 0.0
    sd = d.std(ddof=1) if n >= 2 else 0.0
    if n < 2 or np.all(d == d[0]) or sd == 0.0:  # (sd can round to 0 for unequal values)
        if gap == 0:
            return 1.0 if side == "two-sided" else 0.5
        return 0.0 if (side == "two-sided" or gap > 0) else 1.0
    t = gap / (sd / np.sqrt(n))
    if side == "greater":
        return float(special.stdtr(n - 1, -t))
    return float(2.0 * special.stdtr(n - 1, -abs(t)))


def t_lower_bound(d: np.ndarray, confidence: float = 0.95) -> float:
    """The one-sided lower ``confidence`` bound of the mean of per-run differences ``d`` by
    Student's t: ``mean - t_{confidence, n-1} sd / sqrt(n)`` (the mean itself when the
    differences are all equal or there is one). It lies above ``-margin`` exactly when
    :func:`t_p_value` ``(d, -margin, "greater")`` is below ``1 - confidence``."""
    d = np.asarray(d, dtype=float)
    if d.size < 2 or np.all(d == d[0]):
        return float(d.mean())
    se = d.std(ddof=1) / np.sqrt(d.size)
    return float(d.mean() - special.stdtrit(d.size - 1, confidence) * se)


def bootstrap_p(theta: float, replicates: np.ndarray) -> float:
    """Two-sided bootstrap p-value of a difference being 0.

    The z-test on the bootstrap standard error, ``2 Phi(-|theta| / sd(replicates))``, which
    resolves p-values far below ``1 / n_resamples`` (the tail count of the resamples cannot:
    with 1000 resamples it stops at 0.002, and Holm's correction over 20 conditions would
    turn every clear difference into 0.04). Where that needs what the replicates cannot give
    (theta or some replicates infinite: a time never reached; a zero spread), the tail count
    instead: the share of resamples on the far side of 0, doubled. Resamples where the
    difference is undefined (nan) are left out.
    """
    r = np.asarray(replicates, dtype=float)
    r = r[~np.isnan(r)]
    if r.size == 0 or np.isnan(theta):
        return float("nan")
    if np.isfinite(theta) and np.all(np.isfinite(r)):
        sd = r.std(ddof=1) if r.size > 1 else 0.0
        if sd > 0:
            return float(2.0 * special.ndtr(-abs(theta) / sd))
        return 1.0 if theta == 0 else 0.0
    n = r.size
    below = (np.count_nonzero(r <= 0) + 1) / (n + 1)
    above = (np.count_nonzero(r >= 0) + 1) / (n + 1)
    return float(min(1.0, 2 * min(below, above)))


def holm(p_values: Sequence[float | None]) -> list[float | None]:
    """Holm's step-down adjustment of a family of p-values (None: not in the family).

    The k-th smallest of m p-values is multiplied by m - k + 1, the running maximum taken so
    that the order is kept, and capped at 1. It controls the family-wise error rate under any
    dependence between the tests.
    """
    present = [(p, i) for i, p in enumerate(p_values) if p is not None and not np.isnan(p)]
    out: list[float | None] = [None] * len(p_values)
    m = len(present)
    running = 0.0
    for k, (p, i) in enumerate(sorted(present)):
        running = max(running, min(1.0, (m - k) * p))
        out[i] = running
    return out


def format_p(p: float | None, floor: float = 1e-10) -> str:
    """A p-value as a table prints it: two significant digits, "< 1e-10" below ``floor``."""
    if p is None or np.isnan(p):
        return "-"
    if p < floor:
        return f"< {floor:.0e}"
    return f"{p:.2g}"
