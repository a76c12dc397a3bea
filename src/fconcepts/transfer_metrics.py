"""The field's transfer metrics (Taylor and Stone 2009) of every condition against ``none``,
with paired intervals from one resampling of the runs (:mod:`fconcepts.statistics`).

One call is one table: every condition, every metric and every difference is evaluated on the
same resampled runs. The p-values of one metric across the table's conditions form one family
and carry Holm's correction (``p_holm``). The comparisons are planned (:data:`PLANNED`): each
condition against ``none``; anything else read off the table (which condition is best, two
conditions against each other) is exploratory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from fconcepts import statistics as st
from fconcepts.errors import require
from fconcepts.metrics import (
    PAPER_LEVELS,
    SMOOTHING,
    Metric,
    level_name,
    not_measured,
    reward_levels,
    single_curve_times,
    window_mean,
)

#: Non-inferiority margins, fixed before any run (issue 13): a condition is "not worse than
#: `none`" in a metric when the one-sided 95 % lower bound of its paired difference lies above
#: minus the margin.
MARGINS = {"final_performance": 1.0, "final_greedy_success": 0.005}
#: Coverage of the one-sided bound of the non-inferiority tests.
NONINFERIORITY_CONFIDENCE = 0.95
#: The levels of the total-time metric (Taylor and Stone's total time: the source's training
#: steps counted with the target's).
TOTAL_TIME_LEVELS = (0.5, 0.9)
#: The condition whose jumpstart the others' are divided by (the identification gap: the same
#: advice with the true state).
YARDSTICK = "oracle-state"
PLANNED = ("each condition against `none` (jumpstart, its probability of improvement, total "
           "reward gain, transfer ratio, final-performance and final-greedy differences, times "
           "to each level); non-inferiority to `none` in final performance (margin "
           f"{MARGINS['final_performance']:g} return) and final greedy success (margin "
           f"{MARGINS['final_greedy_success']:g}), one-sided "
           f"{NONINFERIORITY_CONFIDENCE:.0%}; advice quality against `shuffled`. Holm's "
           "correction over the table's conditions, one family per metric. Ranking the "
           "conditions among themselves, or naming the best, is exploratory")


def baseline_metrics(levels: Sequence[float] = PAPER_LEVELS) -> tuple[str, ...]:
    """The metrics of :func:`transfer_metrics` that exist only against the baseline: the
    differences from it, and the times to x % of max (whose levels are fractions of its
    curve)."""
    times = []
    for lev in levels:
        x = level_name(lev)
        times += [f"time_to_{x}", f"time_to_{x}_runs", f"time_to_{x}_runs_censored",
                  f"time_to_{x}_runs_diff"]
    return ("jumpstart", "jumpstart_improvement", "jumpstart_ratio", "final_performance_diff",
            "final_performance_noninferior", "total_reward_gain", "transfer_ratio", *times,
            *(f"total_time_{level_name(lev)}{s}" for lev in TOTAL_TIME_LEVELS
              for s in ("", "_diff")),
            "final_greedy_diff", "final_greedy_success_diff", "final_greedy_success_noninferior")


def transfer_metrics(case: str, returns: dict[str, np.ndarray],
                     advice: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                     greedy: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                     baseline: str = "none", control: str = "shuffled",
                     levels: Sequence[float] = PAPER_LEVELS, n_resamples: int = 1000,
                     seed=0, lengths: dict[str, np.ndarray] | None = None,
                     source_steps: float | None = None,
                     uses_source: Callable[[str], bool] | None = None,
                     groups: np.ndarray | None = None,
                     controls: Sequence[str] = ()) -> list[Metric]:
    """Every condition's metrics, and its paired differences to ``baseline``.

    Parameters
    ----------
    case : str
        Case name written in every row.
    returns : dict of str to ndarray of shape (n_runs, n_episodes)
        Per-run episode returns of each condition, paired by run (all of one shape).
    advice : dict of str to (ndarray, ndarray) of shape (n_runs,), optional
        Advised steps and advised steps with an optimal advised best action, per run.
    greedy : dict of str to (ndarray, ndarray) of shape (n_runs,), optional
        Mean return and success rate (the case's success predicate) of roll-outs of each
        run's final greedy policy.
    baseline, control : str
        The reference condition of every difference, and the control of the advice quality.
    levels : sequence of float
        The x % of max levels of the times (SPEC 8).
    n_resamples : int
        Bootstrap resamples (one resampling for the whole table).
    seed : int or SeedSequence
        Seed of the resampling.
    lengths : dict of str to ndarray of shape (n_runs, n_episodes), optional
        Episode lengths, for the total time (with ``source_steps``).
    source_steps : float, optional
        The source's training steps, counted in the total time of the conditions for which
        ``uses_source`` holds.
    uses_source : callable of str to bool, optional
        Which conditions need the source (default: every condition but the baseline;
        :func:`fconcepts.conditions.uses_source`).
    groups : ndarray of shape (n_runs,), optional
        The source (or map) of each run when several are pooled: the resampling is nested
        (sources, then runs; :class:`fconcepts.statistics.Resampling`).
    controls : sequence of str
        Exploration-only controls (:data:`fconcepts.conditions.EXPLORATION`): every other
        condition but the baseline is also compared with each of those that ran, run by run
        (``jumpstart_vs_<control>``, ``total_reward_vs_<control>``): what the condition gains
        beyond a mere change of exploration.

    Returns
    -------
    list of Metric
        Per condition, in a fixed order (the names of :func:`baseline_metrics` are not
        measured without ``baseline``):

        - ``jumpstart``: mean return over episodes 1-10 minus the baseline's, run by run;
          ``jumpstart_improvement``: the share of runs whose first-10 mean beats the
          baseline's (ties 1/2); ``jumpstart_ratio``: the condition's mean jumpstart over
          :data:`YARDSTICK`'s (when it ran);
        - ``final_performance``: mean return of the last 50 episodes (not an asymptote: the
          curves need not have converged), ``final_performance_diff`` its paired difference,
          ``final_performance_noninferior`` the one-sided lower bound of that difference
          by the paired t (p-value: the one-sided paired t-test of H0 difference <= -margin,
          :data:`MARGINS`; with ``groups``, the nested bootstrap's bound and test);
        - ``total_reward``: the mean summed return, ``total_reward_gain`` its paired
          difference, ``transfer_ratio`` (A - A_base) / A_base with A the area between the
          curve and the floor ``min`` of the baseline's run-mean curve;
        - per level x: ``time_to_x`` (the SPEC 8 single-curve figure, +inf = not reached),
          ``time_to_x_runs`` (the Kaplan-Meier median of the per-run first episodes whose
          10-episode moving mean reaches the level, runs that never do censored),
          ``time_to_x_runs_censored`` (how many runs never reach it) and
          ``time_to_x_runs_diff`` (difference of the medians to the baseline's);
        - with ``lengths``, per level of :data:`TOTAL_TIME_LEVELS`: ``total_time_x``, the
          Kaplan-Meier median of the steps until a run reaches the level, the source's
          training steps added for the conditions that use the source, and its difference;
        - per control of ``controls`` that ran: ``jumpstart_vs_<control>`` and
          ``total_reward_vs_<control>``, the paired differences to it;
        - with ``greedy``: ``final_greedy``, ``final_greedy_success``, their differences and
          the non-inferiority bound of the success;
        - with ``advice``: ``advice_quality`` (share of advised steps whose advised best
          action is optimal), tested against ``control``.

        Intervals are 95 % (BCa where defined, else percentile, said in ``ci_method``;
        nested percentile with ``groups``); p-values are paired t-tests for differences of
        per-run means and paired bootstrap z-tests for times
        (:func:`fconcepts.statistics.bootstrap_p`), with Holm's correction over the
        conditions (``p_holm``).
    """
    shapes = {np.shape(x) for x in returns.values()}
    require(len(returns) >= 1 and len(shapes) == 1 and len(next(iter(shapes))) == 2,
            "returns must be paired runs: one array of shape (n_runs, n_episodes) per "
            f"condition, all of one shape, got {sorted(shapes)}")
    n_runs = next(iter(shapes))[0]
    res = st.Resampling(n_runs, n_resamples, seed, groups)
    table = _Table(case, res)
    has_base = baseline in returns
    uses = uses_source or (lambda name: name != baseline)
    times, reps = single_curve_times(returns, baseline, levels, res) if has_base else ({}, {})
    base = returns.get(baseline)
    if has_base:
        targets = reward_levels(base.mean(axis=0), levels)
        base_first = window_mean(base, "jumpstart")
        floor_area = base.mean(axis=0).min() * base.shape[1]
        base_area = base.sum(axis=1)
        yard = returns.get(YARDSTICK)
        yard_jump = None if yard is None else window_mean(yard, "jumpstart") - base_first
    for name, x in returns.items():
        t = table.of(name, is_base=name == baseline)
        first, last, area = window_mean(x, "jumpstart"), window_mean(x, "final"), x.sum(axis=1)
        if not has_base:
            t.none("jumpstart", "jumpstart_improvement")
            if YARDSTICK in returns:
                t.none("jumpstart_ratio")
            t.own("final_performance", last)
            t.none("final_performance_diff", "final_performance_noninferior")
            t.own("total_reward", area)
            t.none("total_reward_gain", "transfer_ratio")
            for lev in levels:
                x_ = level_name(lev)
                t.none(f"time_to_{x_}", f"time_to_{x_}_runs", f"time_to_{x_}_runs_censored",
                       f"time_to_{x_}_runs_diff")
            if lengths is not None:
                t.none(*(f"total_time_{level_name(lev)}{s}" for lev in TOTAL_TIME_LEVELS
                         for s in ("", "_diff")))
            continue
        t.diff("jumpstart", first, base_first)
        t.row("jumpstart_improvement", res.estimate(st.mean_of(st.improvement_indicator(
            first, base_first))), None)
        if yard_jump is not None:
            jump = first - base_first
            t.row("jumpstart_ratio", res.estimate(lambda i, j=jump: _ratio(j, yard_jump, i)),
                  None)
        t.own("final_performance", last)
        d_last = t.diff("final_performance_diff", last, window_mean(base, "final"))
        t.noninferior("final_performance_noninferior", d_last, MARGINS["final_performance"])
        t.own("total_reward", area)
        t.diff("total_reward_gain", area, base.sum(axis=1))
        t.row("transfer_ratio", res.estimate(
            lambda i, a=area: _ratio(a - base_area, base_area - floor_area, i)), None)
        for li, lev in enumerate(levels):
            x_ = level_name(lev)
            with np.errstate(invalid="ignore"):  # both never reach it: undefined, left out
                gap = reps[name][:, li] - reps[baseline][:, li]
            with np.errstate(invalid="ignore"):
                g0 = times[name][li].value - times[baseline][li].value
            t.row(f"time_to_{x_}", times[name][li], st.bootstrap_p(g0, gap))
            tr, ob = st.first_reach(x, targets[li], SMOOTHING)
            tb, obb = st.first_reach(base, targets[li], SMOOTHING)
            t.km(f"time_to_{x_}_runs", tr, ob, tb, obb)
        if lengths is not None:
            steps = np.cumsum(lengths[name], axis=1)
            b_steps = np.cumsum(lengths[baseline], axis=1)
            for lev in TOTAL_TIME_LEVELS:
                target = reward_levels(base.mean(axis=0), (lev,))[0]
                extra = float(source_steps or 0.0) if uses(name) else 0.0
                tr, ob = _steps_to(x, steps, target)
                tb, obb = _steps_to(base, b_steps, target)
                t.km(f"total_time_{level_name(lev)}", tr + extra, ob, tb, obb, censored=False)
        for c in controls:
            if c in returns and name not in (baseline, c):
                y = returns[c]
                t.diff(f"jumpstart_vs_{c}", first, window_mean(y, "jumpstart"))
                t.diff(f"total_reward_vs_{c}", area, y.sum(axis=1))
    for name, pair in (greedy or {}).items():
        t = table.of(name, is_base=name == baseline)
        t.own("final_greedy", pair[0])
        t.own("final_greedy_success", pair[1])
        if baseline not in greedy:
            t.none("final_greedy_diff", "final_greedy_success_diff",
                   "final_greedy_success_noninferior")
            continue
        t.diff("final_greedy_diff", pair[0], greedy[baseline][0])
        d = t.diff("final_greedy_success_diff", pair[1], greedy[baseline][1])
        t.noninferior("final_greedy_success_noninferior", d, MARGINS["final_greedy_success"])
    for name, (adv, good) in (advice or {}).items():
        if adv.sum() == 0:
            continue
        t = table.of(name, is_base=name == control)
        est = res.estimate(lambda i, a=adv, g=good: g[i].sum(axis=-1)
                           / np.maximum(a[i].sum(axis=-1), 1))
        p = None
        if control in advice and name != control:
            c_adv, c_good = advice[control]
            p = st.t_p_value(good / np.maximum(adv, 1) - c_good / np.maximum(c_adv, 1))
        t.row("advice_quality", est, p)
    return table.finish(baseline)


def _ratio(num: np.ndarray, den: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Mean of ``num`` over mean of ``den`` per resample; undefined (nan) where the
    denominator's mean is not positive."""
    d = den[idx].mean(axis=-1)
    return np.where(d > 0, num[idx].mean(axis=-1) / np.where(d > 0, d, 1.0), np.nan)


def _steps_to(x: np.ndarray, steps: np.ndarray, target: float) -> tuple[np.ndarray, np.ndarray]:
    """Per run: the steps taken until the episode where its moving mean first reaches
    ``target`` (its total steps, censored, when it never does)."""
    ep, ob = st.first_reach(x, target, SMOOTHING)
    return steps[np.arange(x.shape[0]), ep.astype(int) - 1].astype(float), ob


class _Table:
    """The rows of one table, built condition by condition; Holm's correction at the end."""

    def __init__(self, case: str, res: st.Resampling) -> None:
        self.case, self.res, self.rows = case, res, []
        self.base_km: dict[str, tuple[float, np.ndarray]] = {}  # the baseline's medians

    def of(self, name: str, is_base: bool) -> _Rows:
        return _Rows(self, name, is_base)

    def finish(self, baseline: str) -> list[Metric]:
        metrics = dict.fromkeys(r.metric for r in self.rows)
        out = list(self.rows)
        for m in metrics:
            at = [k for k, r in enumerate(out) if r.metric == m]
            adjusted = st.holm([out[k].p_value for k in at])
            for k, p in zip(at, adjusted, strict=True):
                if p is not None:
                    r = out[k]
                    out[k] = Metric(r.case, r.condition, r.metric, r.value, r.ci_low,
                                    r.ci_high, r.p_value, p, r.ci_method)
        return out


class _Rows:
    """Adds the rows of one condition to a :class:`_Table`."""

    def __init__(self, table: _Table, name: str, is_base: bool) -> None:
        self.t, self.name, self.is_base = table, name, is_base

    def row(self, metric: str, e: st.Estimate, p: float | None) -> None:
        self.t.rows.append(Metric(self.t.case, self.name, metric, e.value, e.low, e.high,
                                  None if self.is_base else p, None, e.method))

    def none(self, *metrics: str) -> None:
        self.t.rows += [not_measured(self.t.case, self.name, m) for m in metrics]

    def own(self, metric: str, values: np.ndarray) -> None:
        self.row(metric, self.t.res.estimate(st.mean_of(values)), None)

    def diff(self, metric: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """A paired difference of per-run values: its interval and p-value (the paired
        t-test; with pooled sources, the nested bootstrap's test, since runs of one source
        are not independent of each other)."""
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        res = self.t.res
        p = st.bootstrap_p(float(d.mean()), res.replicates(st.mean_of(d))) if res.nested \
            else st.t_p_value(d)
        self.row(metric, res.estimate(st.mean_of(d)), p)
        return d

    def noninferior(self, metric: str, d: np.ndarray, margin: float) -> None:
        """The one-sided lower bound of a paired difference and the test of H0: difference
        <= -margin, made by one procedure so that they agree (bound above -margin exactly
        when p < 1 - confidence): the paired t's, or with pooled sources the nested
        bootstrap's (its percentile bound and the share of resamples at or below -margin)."""
        res = self.t.res
        conf = NONINFERIORITY_CONFIDENCE
        if res.nested:
            reps = res.replicates(st.mean_of(d))
            bound = res.lower_bound(st.mean_of(d), conf).low
            p = (np.count_nonzero(reps <= -margin) + 1) / (reps.size + 1)
            how = st.NESTED
        else:
            bound = st.t_lower_bound(d, conf)
            p = st.t_p_value(d, null=-margin, side="greater")
            how = "paired t"
        self.t.rows.append(Metric(self.t.case, self.name, metric, bound, None, None,
                                  None if self.is_base else p, None,
                                  f"one-sided {conf:.0%} lower bound ({how}), "
                                  f"margin -{margin:g}"))

    def km(self, metric: str, t: np.ndarray, ob: np.ndarray, tb: np.ndarray, obb: np.ndarray,
           censored: bool = True) -> None:
        res = self.t.res
        mine = st.km_median_of(t, ob)
        r_mine = res.replicates(mine)
        if self.is_base or metric not in self.t.base_km:  # the baseline's comes first
            self.t.base_km[metric] = (res.value(st.km_median_of(tb, obb)),
                                      res.replicates(st.km_median_of(tb, obb)))
        v_base, r_base = self.t.base_km[metric]
        value = res.value(mine)
        self.row(metric, res.percentile(value, r_mine), None)
        if censored:
            n = float(np.count_nonzero(~ob))
            self.t.rows.append(Metric(self.t.case, self.name, f"{metric}_censored", n, None,
                                      None, None, None, "count of runs that never reach it"))
        with np.errstate(invalid="ignore"):  # inf - inf: undefined (nan), left out
            gap, g0 = r_mine - r_base, value - v_base
        p = None if self.is_base else st.bootstrap_p(g0, gap)
        self.row(f"{metric}_diff", res.percentile(g0, gap), p)
