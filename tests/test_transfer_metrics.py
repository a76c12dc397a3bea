"""The field's transfer metrics (Taylor and Stone 2009) against hand-computed values."""

import numpy as np
import pytest

from fconcepts.metrics import bootstrap_mean_ci, transfer_metrics


def synthetic():
    """none: runs e and e + 2 (e = 0..11); cond: none + 3. By hand:
    jumpstart = mean over runs of (first-10 mean of cond - of none) = 3;
    asymptotic (last 12 episodes, all of them) = mean of e + 3 and e + 5 = 5.5 + 4 = 9.5;
    total reward: none runs sum to 66 and 90 (mean 78), cond to 102 and 126 (mean 114);
    transfer ratio: floor = min of none's run-mean curve (e + 1) = 1, so A_none = 78 - 12 = 66
    and the ratio is (114 - 78) / 66 = 6 / 11;
    time to x % of max: R0 = 1, Rmax = 12, levels 1 + 11 x = 5.4, 6.5, 7.6, 8.7, 9.8, 10.9;
    none's curve e + 1 reaches them at episodes 6, 7, 8, 9, 10, 11; cond's e + 4 at 3 .. 8."""
    e = np.arange(12, dtype=float)
    none = np.stack([e, e + 2])
    return {"none": none, "cond": none + 3}


def test_metrics_by_hand():
    rows = {(r.condition, r.metric): r for r in transfer_metrics("toy", synthetic(),
                                                                  n_resamples=200)}
    assert rows[("cond", "jumpstart")].value == pytest.approx(3.0)
    assert (rows[("cond", "jumpstart")].ci_low, rows[("cond", "jumpstart")].ci_high) == (3, 3)
    assert rows[("cond", "asymptotic")].value == pytest.approx(9.5)
    assert rows[("cond", "total_reward")].value == pytest.approx(114.0)
    assert rows[("none", "total_reward")].value == pytest.approx(78.0)
    assert rows[("cond", "transfer_ratio")].value == pytest.approx(6 / 11)
    assert rows[("none", "transfer_ratio")].value == 0.0
    for lev, ep_none, ep_cond in zip((40, 50, 60, 70, 80, 90), range(6, 12), range(3, 9),
                                     strict=True):
        assert rows[("none", f"time_to_{lev}")].value == ep_none
        assert rows[("cond", f"time_to_{lev}")].value == ep_cond
    assert rows[("none", "jumpstart")].p_value is None
    assert rows[("cond", "jumpstart")].p_value == 0.0  # a constant, non-zero difference


def test_advice_quality_is_pooled_and_tested_against_the_control():
    ret = synthetic()
    advice = {"cond": (np.array([10, 30]), np.array([5, 15])),
              "shuffled": (np.array([10, 10]), np.array([1, 3]))}
    rows = {(r.condition, r.metric): r for r in transfer_metrics("toy", ret, advice,
                                                                  n_resamples=200)}
    assert rows[("cond", "advice_quality")].value == pytest.approx(20 / 40)
    assert rows[("shuffled", "advice_quality")].value == pytest.approx(4 / 20)
    assert rows[("shuffled", "advice_quality")].p_value is None
    assert rows[("cond", "advice_quality")].p_value is not None


def test_final_greedy_metrics_are_run_means_tested_against_the_baseline():
    e = np.arange(12, dtype=float)
    ret = {"none": np.stack([e, e + 1, e + 3]), "cond": np.stack([e, e + 1, e + 3]) + 2}
    greedy = {"none": (np.array([100.0, 120.0, 80.0]), np.array([1.0, 1.0, 0.5])),
              "cond": (np.array([90.0, 130.0, 50.0]), np.array([1.0, 1.0, 0.0]))}
    rows = {(r.condition, r.metric): r for r in transfer_metrics("toy", ret, None, greedy,
                                                                  n_resamples=200)}
    assert rows[("cond", "final_greedy")].value == pytest.approx(90.0)
    assert rows[("none", "final_greedy")].value == pytest.approx(100.0)
    assert rows[("cond", "final_greedy_success")].value == pytest.approx(2 / 3)
    assert rows[("none", "final_greedy")].p_value is None
    # paired differences -10, +10, -30: t = -10 / (20 / sqrt 3), two-sided p
    from scipy import stats
    assert rows[("cond", "final_greedy")].p_value == pytest.approx(
        stats.ttest_rel([90.0, 130.0, 50.0], [100.0, 120.0, 80.0]).pvalue)


def test_bootstrap_interval_covers_the_mean_about_95_percent():
    """200 samples of 40 draws of N(3, 2): the BCa interval should cover 3 in about 95 % of
    them; binomial sd is 1.5 %, so [0.89, 0.99] fails only for a badly wrong interval."""
    rng = np.random.default_rng(7)
    hits = 0
    for k in range(200):
        lo, hi = bootstrap_mean_ci(rng.normal(3.0, 2.0, 40), n_resamples=400, seed=k)
        hits += lo <= 3.0 <= hi
    assert 0.89 <= hits / 200 <= 0.99


def test_bootstrap_interval_narrows_with_more_runs():
    rng = np.random.default_rng(1)
    lo1, hi1 = bootstrap_mean_ci(rng.normal(size=20), n_resamples=400)
    lo2, hi2 = bootstrap_mean_ci(rng.normal(size=2000), n_resamples=400)
    assert hi2 - lo2 < (hi1 - lo1) / 3
