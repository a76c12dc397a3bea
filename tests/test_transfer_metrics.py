"""The field's transfer metrics (Taylor and Stone 2009) against hand-computed values."""

import numpy as np
import pytest
from scipy import stats

from fconcepts import statistics as st
from fconcepts.transfer_metrics import MARGINS, baseline_metrics, transfer_metrics


def synthetic():
    """none: runs e and e + 2 (e = 0..11); cond: none + 3. By hand:
    jumpstart = mean over runs of (first-10 mean of cond - of none) = 3;
    final performance (last 12 episodes, all of them) = mean of e + 3 and e + 5 = 5.5 + 4 = 9.5;
    total reward: none runs sum to 66 and 90 (mean 78), cond to 102 and 126 (mean 114);
    transfer ratio: floor = min of none's run-mean curve (e + 1) = 1, so A_none = 78 - 12 = 66
    and the ratio is (114 - 78) / 66 = 6 / 11;
    time to x % of max: R0 = 1, Rmax = 12, levels 1 + 11 x = 5.4, 6.5, 7.6, 8.7, 9.8, 10.9;
    none's curve e + 1 reaches them at episodes 6, 7, 8, 9, 10, 11; cond's e + 4 at 3 .. 8."""
    e = np.arange(12, dtype=float)
    none = np.stack([e, e + 2])
    return {"none": none, "cond": none + 3}


def rows_of(*args, **kw):
    return {(r.condition, r.metric): r for r in transfer_metrics(*args, **kw)}


def test_metrics_by_hand():
    rows = rows_of("toy", synthetic(), n_resamples=200)
    assert rows[("cond", "jumpstart")].value == pytest.approx(3.0)
    # a constant difference: every resample gives 3, said, never a silent zero-width BCa
    j = rows[("cond", "jumpstart")]
    assert (j.ci_low, j.ci_high) == (3, 3) and "every resample gives the same" in j.ci_method
    assert rows[("cond", "jumpstart_improvement")].value == 1.0  # both runs beat none
    assert rows[("cond", "final_performance")].value == pytest.approx(9.5)
    assert rows[("cond", "final_performance_diff")].value == pytest.approx(3.0)
    assert rows[("cond", "total_reward")].value == pytest.approx(114.0)
    assert rows[("none", "total_reward")].value == pytest.approx(78.0)
    assert rows[("cond", "total_reward_gain")].value == pytest.approx(36.0)
    assert rows[("cond", "transfer_ratio")].value == pytest.approx(6 / 11)
    assert rows[("none", "transfer_ratio")].value == 0.0
    for lev, ep_none, ep_cond in zip((40, 50, 60, 70, 80, 90), range(6, 12), range(3, 9),
                                     strict=True):
        assert rows[("none", f"time_to_{lev}")].value == ep_none
        assert rows[("cond", f"time_to_{lev}")].value == ep_cond
    assert rows[("none", "jumpstart")].p_value is None
    assert rows[("cond", "jumpstart")].p_value == 0.0  # a constant, non-zero difference
    assert "asymptotic" not in {m for _, m in rows}  # named for what it is


def test_per_run_times_by_hand():
    """Per run, 10-episode moving means. None's run e: at episode t <= 10 the mean of
    e[0..t-1] is (t - 1) / 2 < 5.4; at t = 11 the window is e[1..10], mean 5.5 >= 5.4: 11.
    Its run e + 2: (t - 1) / 2 + 2 >= 5.4 first at t = 8. The KM median of {11, 8} (no
    censoring) is the ceil(2/2) = 1st smallest: 8."""
    rows = rows_of("toy", synthetic(), n_resamples=200)
    x = synthetic()["none"]
    t, e = st.first_reach(x, 5.4, 10)
    assert t.tolist() == [11.0, 8.0] and e.all()
    assert rows[("none", "time_to_40_runs")].value == 8.0
    assert rows[("none", "time_to_40_runs_censored")].value == 0.0
    # none's run e never reaches 10.9 within 12 episodes (its last moving mean is 6.5)
    assert rows[("none", "time_to_90_runs_censored")].value >= 1.0
    assert rows[("cond", "time_to_40_runs_diff")].value == \
        rows[("cond", "time_to_40_runs")].value - 8.0


def test_total_time_counts_the_source_steps_of_the_conditions_that_use_it():
    """Every episode 2 steps long: to reach a level at episode t a run has taken 2 t steps;
    the source's 1000 steps are added for ``cond`` (it uses the source), not for ``explore``."""
    ret = synthetic()
    ret["explore"] = ret["cond"].copy()
    lengths = {c: np.full((2, 12), 2) for c in ret}
    rows = rows_of("toy", ret, n_resamples=100, lengths=lengths, source_steps=1000,
                   uses_source=lambda c: c == "cond")
    for lev in ("50", "90"):
        own = rows[("explore", f"total_time_{lev}")].value
        assert rows[("cond", f"total_time_{lev}")].value == own + 1000
    t, e = st.first_reach(ret["cond"], 1 + 11 * 0.5, 10)
    assert rows[("explore", "total_time_50")].value == st.km_median(2 * t, e)


def test_noninferiority_against_the_margin():
    """Per-run differences of the final performance -0.4, -0.6, -0.5, -0.5 (mean -0.5, sd
    0.08): the one-sided lower bound is about -0.6, above -1.0: non-inferior; the one-sided
    p-value of H0 d <= -1 is the t-test's."""
    e = np.arange(60, dtype=float)
    none = np.stack([e, e + 1, e + 2, e + 3])
    cond = none + np.array([-0.4, -0.6, -0.5, -0.5])[:, None]
    rows = rows_of("toy", {"none": none, "cond": cond}, n_resamples=500)
    r = rows[("cond", "final_performance_noninferior")]
    assert -MARGINS["final_performance"] < r.value < -0.5
    assert r.p_value == pytest.approx(stats.ttest_1samp(
        [-0.4, -0.6, -0.5, -0.5], -MARGINS["final_performance"], alternative="greater").pvalue)
    assert "one-sided 95% lower bound (paired t)" in r.ci_method and "margin -1" in r.ci_method
    d = np.array([-0.4, -0.6, -0.5, -0.5])
    assert r.value == pytest.approx(d.mean() - stats.t.ppf(0.95, 3) * d.std(ddof=1) / 2)
    worse = rows_of("toy", {"none": none, "cond": none - 3.0}, n_resamples=500)
    assert worse[("cond", "final_performance_noninferior")].value < -1.0


def test_holm_over_the_conditions_of_one_table():
    rng = np.random.default_rng(0)
    base = rng.normal(0, 1, (30, 20))
    ret = {"none": base, **{f"c{k}": base + rng.normal(0.2 * k, 1, (30, 20))
                            for k in range(4)}}
    rows = transfer_metrics("toy", ret, n_resamples=200)
    jump = [r for r in rows if r.metric == "jumpstart" and r.condition != "none"]
    assert [r.p_holm for r in jump] == pytest.approx(st.holm([r.p_value for r in jump]))
    assert all(r.p_holm >= r.p_value for r in jump)


def test_advice_quality_is_pooled_and_tested_against_the_control():
    ret = synthetic()
    advice = {"cond": (np.array([10, 30]), np.array([5, 15])),
              "shuffled": (np.array([10, 10]), np.array([1, 3]))}
    rows = rows_of("toy", ret, advice, n_resamples=200)
    assert rows[("cond", "advice_quality")].value == pytest.approx(20 / 40)
    assert rows[("shuffled", "advice_quality")].value == pytest.approx(4 / 20)
    assert rows[("shuffled", "advice_quality")].p_value is None
    assert rows[("cond", "advice_quality")].p_value is not None


def test_final_greedy_metrics_and_their_paired_differences():
    e = np.arange(12, dtype=float)
    ret = {"none": np.stack([e, e + 1, e + 3]), "cond": np.stack([e, e + 1, e + 3]) + 2}
    greedy = {"none": (np.array([100.0, 120.0, 80.0]), np.array([1.0, 1.0, 0.5])),
              "cond": (np.array([90.0, 130.0, 50.0]), np.array([1.0, 1.0, 0.0]))}
    rows = rows_of("toy", ret, None, greedy, n_resamples=200)
    assert rows[("cond", "final_greedy")].value == pytest.approx(90.0)
    assert rows[("none", "final_greedy")].value == pytest.approx(100.0)
    assert rows[("cond", "final_greedy_success")].value == pytest.approx(2 / 3)
    assert rows[("cond", "final_greedy_diff")].value == pytest.approx(-10.0)
    assert rows[("none", "final_greedy_diff")].p_value is None
    # paired differences -10, +10, -30: the paired t-test's two-sided p
    assert rows[("cond", "final_greedy_diff")].p_value == pytest.approx(
        stats.ttest_rel([90.0, 130.0, 50.0], [100.0, 120.0, 80.0]).pvalue)
    assert rows[("cond", "final_greedy_success_diff")].value == pytest.approx(-0.5 / 3)
    assert rows[("cond", "final_greedy_success_noninferior")].value < -0.005


def test_jumpstart_ratio_to_the_yardstick():
    """oracle-state's jumpstart is 4, cond's 3 (both constant): the ratio is 3/4."""
    ret = synthetic()
    ret["oracle-state"] = ret["none"] + 4
    rows = rows_of("toy", ret, n_resamples=100)
    assert rows[("cond", "jumpstart_ratio")].value == pytest.approx(0.75)
    assert rows[("oracle-state", "jumpstart_ratio")].value == pytest.approx(1.0)


def test_conditions_against_the_exploration_controls():
    ret = synthetic()
    ret["optimistic"] = ret["none"] + 1
    rows = rows_of("toy", ret, n_resamples=100, controls=("optimistic", "count-bonus"))
    assert rows[("cond", "jumpstart_vs_optimistic")].value == pytest.approx(2.0)
    assert rows[("cond", "total_reward_vs_optimistic")].value == pytest.approx(24.0)
    assert ("optimistic", "jumpstart_vs_optimistic") not in rows
    assert ("none", "jumpstart_vs_optimistic") not in rows
    assert not any("count-bonus" in m for _, m in rows)  # it did not run


def test_every_baseline_metric_is_a_row_with_the_baseline():
    ret = synthetic()
    ret["oracle-state"] = ret["none"] + 4
    greedy = {c: (np.ones(2), np.ones(2)) for c in ret}
    rows = rows_of("toy", ret, None, greedy, n_resamples=50,
                   lengths={c: np.ones((2, 12)) for c in ret})
    for m in baseline_metrics():
        assert ("cond", m) in rows and rows[("cond", m)].measured, m


def test_nested_groups_widen_the_jumpstart_interval():
    """Two sources whose gains differ (+1 and +9) pooled: the nested interval spans them,
    while the runs-only one (each source's runs nearly constant) is narrower."""
    rng = np.random.default_rng(1)
    none = rng.normal(0, 0.1, (40, 12))
    gain = np.repeat([1.0, 9.0, 3.0, 6.0], 10)[:, None]
    ret = {"none": none, "cond": none + gain + rng.normal(0, 0.1, (40, 12))}
    flat = rows_of("toy", ret, n_resamples=500)[("cond", "jumpstart")]
    nested = rows_of("toy", ret, n_resamples=500,
                     groups=np.repeat(np.arange(4), 10))[("cond", "jumpstart")]
    assert nested.ci_method == st.NESTED
    assert nested.ci_high - nested.ci_low > 1.5 * (flat.ci_high - flat.ci_low)
