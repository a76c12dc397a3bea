"""Metrics on tiny synthetic curves, computed by hand."""

import numpy as np
import pytest
from scipy import stats

from fconcepts.errors import InputError
from fconcepts.metrics import (
    FINAL_EPISODES,
    JUMPSTART_EPISODES,
    episode_window,
    episodes_to_reach,
    mean_band,
    paired_difference,
    reward_levels,
    single_curve_times,
    window_mean,
)
from fconcepts.statistics import Resampling


def test_x_percent_of_max_by_hand():
    """Baseline run-mean curve: runs [0, 4, 6, 10, 8] and [0, 2, 6, 6, 10] -> mean
    [0, 3, 6, 8, 9]: R0 = 0, Rmax = 9, so 40 % .. 90 % are 3.6, 4.5, 5.4, 6.3, 7.2, 8.1.
    The baseline reaches 3.6, 4.5 and 5.4 at episode 3 (value 6), 6.3 and 7.2 at episode 4
    (value 8), 8.1 at episode 5 (value 9). A transfer curve [5, 7, 9, 9, 9] reaches the
    first four at episode 1 or 2 (5 >= 3.6 and 4.5; 7 >= 5.4 and 6.3), 7.2 and 8.1 at 3."""
    none = np.array([[0, 4, 6, 10, 8], [0, 2, 6, 6, 10]], float)
    hier = np.array([[5, 7, 9, 9, 9], [5, 7, 9, 9, 9]], float)
    np.testing.assert_allclose(reward_levels(none.mean(0)), [3.6, 4.5, 5.4, 6.3, 7.2, 8.1])
    np.testing.assert_array_equal(episodes_to_reach(none.mean(0), reward_levels(none.mean(0))),
                                  [3, 3, 3, 4, 4, 5])
    est, reps = single_curve_times({"none": none, "hierarchy": hier}, "none",
                                   (0.4, 0.5, 0.6, 0.7, 0.8, 0.9), Resampling(2, 50, seed=1))
    assert [e.value for e in est["none"]] == [3, 3, 3, 4, 4, 5]
    assert [e.value for e in est["hierarchy"]] == [1, 1, 2, 2, 3, 3]
    assert reps["none"].shape == (50, 6)
    for c in est:  # every interval holds its point estimate
        assert all(e.low <= e.value <= e.high for e in est[c])


def test_never_reached_is_zero():
    np.testing.assert_array_equal(episodes_to_reach(np.array([0.0, 1.0]), np.array([0.5, 2.0])),
                                  [2, 0])


def test_single_curve_levels_are_recomputed_in_each_resample():
    """Resample (run 0, run 0) of none [0, 10] / [0, 2]: its curve [0, 10] has levels from
    R0 = 0, Rmax = 10 (so 50 % = 5), not the full data's (R0 = 0, Rmax = 6: 3). The
    condition [4, 4] then reaches 50 % never in that resample (+inf), and at episode 1 on
    the full data."""
    none = np.array([[0.0, 10.0], [0.0, 2.0]])
    cond = np.array([[4.0, 4.0], [4.0, 4.0]])
    res = Resampling(2, 1, seed=0)
    res.idx = np.array([[0, 0]])  # the one resample: run 0 twice
    res.__dict__.pop("_weights", None)
    est, reps = single_curve_times({"none": none, "cond": cond}, "none", (0.5,), res)
    assert est["cond"][0].value == 1.0
    assert reps["cond"][0, 0] == np.inf
    # the point lies outside the (one-resample) percentile interval: widened, and said
    assert (est["cond"][0].low, est["cond"][0].high) == (1.0, np.inf)
    assert "widened to the point estimate" in est["cond"][0].method


def test_a_never_reached_level_is_inf_in_the_single_curve_figure():
    none = np.array([[0.0, 10.0], [0.0, 10.0]])
    flat = np.zeros((2, 2))
    est, _ = single_curve_times({"none": none, "flat": flat}, "none", (0.5,),
                                Resampling(2, 20, seed=0))
    assert est["flat"][0].value == np.inf and est["flat"][0].low == np.inf


def test_mean_band_matches_t_interval():
    x = np.array([[1.0, 2.0], [3.0, 2.0], [5.0, 2.0]])
    mean, lo, hi = mean_band(x)
    half = stats.t.ppf(0.975, 2) * 2.0 / np.sqrt(3)  # sd of [1, 3, 5] is 2
    np.testing.assert_allclose(mean, [3.0, 2.0])
    np.testing.assert_allclose(lo, [3.0 - half, 2.0])
    np.testing.assert_allclose(hi, [3.0 + half, 2.0])


def test_paired_difference_by_hand():
    a = np.array([3.0, 5.0, 7.0, 9.0])
    b = np.array([1.0, 4.0, 4.0, 8.0])  # d = [2, 1, 3, 1]: mean 1.75, sd 0.9574
    r = paired_difference(a, b)
    sd = np.std([2, 1, 3, 1], ddof=1)
    half = stats.t.ppf(0.975, 3) * sd / 2
    assert r.diff == pytest.approx(1.75)
    assert (r.low, r.high) == pytest.approx((1.75 - half, 1.75 + half))
    assert r.p_value == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert r.n == 4


def test_episode_windows_are_clipped_and_mean_per_run():
    assert episode_window(500, "jumpstart") == slice(0, JUMPSTART_EPISODES)
    assert episode_window(500, "final") == slice(500 - FINAL_EPISODES, 500)
    assert episode_window(4, "jumpstart") == slice(0, 4) == episode_window(4, "final")
    x = np.arange(2 * 60, dtype=float).reshape(2, 60)
    np.testing.assert_array_equal(window_mean(x, "jumpstart"), [4.5, 64.5])
    np.testing.assert_array_equal(window_mean(x, "final"), [34.5, 94.5])
    with pytest.raises(InputError, match="window must be one of"):
        episode_window(10, "middle")
