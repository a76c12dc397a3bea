"""Metrics on tiny synthetic curves, computed by hand."""

import numpy as np
import pytest
from scipy import stats

from fconcepts.errors import InputError
from fconcepts.metrics import (
    ASYMPTOTE_EPISODES,
    JUMPSTART_EPISODES,
    episode_window,
    episodes_to_reach,
    mean_band,
    paired_difference,
    reward_levels,
    threshold_table,
    window_mean,
)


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
    tab = threshold_table({"none": none, "hierarchy": hier}, n_boot=50, seed=1)
    np.testing.assert_array_equal(tab.episodes["none"], [3, 3, 3, 4, 4, 5])
    np.testing.assert_array_equal(tab.episodes["hierarchy"], [1, 1, 2, 2, 3, 3])
    # identical runs: every resample gives the same figure
    np.testing.assert_array_equal(tab.low["hierarchy"], tab.high["hierarchy"])


def test_never_reached_is_zero():
    np.testing.assert_array_equal(episodes_to_reach(np.array([0.0, 1.0]), np.array([0.5, 2.0])),
                                  [2, 0])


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
    assert episode_window(500, "asymptote") == slice(500 - ASYMPTOTE_EPISODES, 500)
    assert episode_window(4, "jumpstart") == slice(0, 4) == episode_window(4, "asymptote")
    x = np.arange(2 * 60, dtype=float).reshape(2, 60)
    np.testing.assert_array_equal(window_mean(x, "jumpstart"), [4.5, 64.5])
    np.testing.assert_array_equal(window_mean(x, "asymptote"), [34.5, 94.5])
    with pytest.raises(InputError, match="window must be one of"):
        episode_window(10, "middle")
