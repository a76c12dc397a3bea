"""The paired statistics (:mod:`fconcepts.statistics`) against hand-worked examples, scipy, and
simulated data whose truth is known."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs
from scipy import stats

from fconcepts import statistics as st
from fconcepts.errors import InputError


def test_bca_matches_scipy_on_a_mean():
    """The same BCa, computed by hand and by scipy on the same data: the intervals differ
    only by the resamples drawn (2000 each), by far less than their width."""
    v = np.random.default_rng(0).normal(1.0, 2.0, 200)
    e = st.Resampling(200, 4000, seed=1).estimate(st.mean_of(v))
    ref = stats.bootstrap((v,), np.mean, n_resamples=4000, method="BCa",
                          rng=np.random.default_rng(1)).confidence_interval
    assert e.method == st.BCA and e.value == pytest.approx(v.mean())
    width = ref.high - ref.low
    assert abs(e.low - ref.low) < 0.05 * width and abs(e.high - ref.high) < 0.05 * width


def test_bca_on_skewed_data_shifts_right_of_the_percentile_interval():
    """Exponential data: the mean's sampling distribution is right-skewed, so BCa moves both
    ends to the right of the percentile interval (Efron and Tibshirani 1993, ch. 14)."""
    v = np.random.default_rng(3).exponential(1.0, 60)
    res = st.Resampling(60, 4000, seed=2)
    bca, pct = res.estimate(st.mean_of(v)), res.estimate(st.mean_of(v), bca=False)
    assert pct.method == st.PERCENTILE
    assert bca.low > pct.low and bca.high > pct.high


def test_a_failed_bca_falls_back_to_the_percentile_interval_and_says_why():
    res = st.Resampling(30, 500, seed=0)
    constant = res.estimate(st.mean_of(np.full(30, 2.5)))
    assert (constant.low, constant.high) == (2.5, 2.5)
    assert constant.method == f"{st.PERCENTILE} (BCa undefined: every resample gives the same " \
                              "value)"
    # the number of distinct runs: every resample of 30 has fewer than all 30, so no resample
    # lies above the estimate and BCa's bias correction is infinite
    def distinct(idx):
        idx = np.atleast_2d(idx)
        return np.array([np.unique(r).size for r in idx], dtype=float)

    e = res.estimate(distinct)
    assert e.value == 30 and e.high < 30
    assert e.method == f"{st.PERCENTILE} (BCa undefined: no resample lies on one side of the " \
                       "estimate)"


def test_undefined_resamples_are_left_out_and_counted():
    res = st.Resampling(10, 200, seed=0)
    v = np.arange(10.0)

    def stat(idx):
        out = v[idx].mean(axis=-1)
        return np.where(out > 6, np.nan, out)

    e = res.estimate(stat)
    assert e.method.startswith(st.PERCENTILE + " (") and "undefined, left out" in e.method
    assert e.high <= 6


def test_one_resampling_pairs_every_statistic():
    """Two conditions and their difference on the same resamples: the difference's replicates
    are the difference of the replicates, so its interval is the paired one."""
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=50), rng.normal(size=50)
    res = st.Resampling(50, 300, seed=4)
    np.testing.assert_allclose(res.replicates(st.mean_of(a - b)),
                               res.replicates(st.mean_of(a)) - res.replicates(st.mean_of(b)))
    w = res.weights()
    np.testing.assert_allclose(w @ a / 50, res.replicates(st.mean_of(a)))
    assert w.sum(axis=1).tolist() == [50.0] * 300


def test_pairing_narrows_the_interval_when_runs_share_their_noise():
    """Shared per-run noise (the run's seed) cancels in the paired difference."""
    rng = np.random.default_rng(6)
    shared = rng.normal(0, 10, 200)
    a, b = shared + 1.0 + rng.normal(0, 1, 200), shared + rng.normal(0, 1, 200)
    res = st.Resampling(200, 2000, seed=0)
    paired = res.estimate(st.mean_of(a - b))
    ea, eb = res.estimate(st.mean_of(a)), res.estimate(st.mean_of(b))
    assert paired.low > 0
    assert paired.high - paired.low < 0.2 * ((ea.high - ea.low) + (eb.high - eb.low))


def test_lower_bound_is_the_one_sided_level():
    v = np.random.default_rng(8).normal(0.0, 1.0, 400)
    res = st.Resampling(400, 4000, seed=3)
    one = res.lower_bound(st.mean_of(v), 0.95)
    two = res.estimate(st.mean_of(v), 0.90)
    assert one.low == pytest.approx(two.low) and one.high == np.inf


def test_nested_resampling_draws_sources_then_runs():
    groups = np.repeat([7, 3, 9], 4)
    res = st.Resampling(12, 500, seed=0, groups=groups)
    assert res.nested and res.idx.shape == (500, 12)
    for row in res.idx[:50]:
        blocks = row.reshape(3, 4)
        for blk in blocks:  # each block: runs of one source only
            assert len(set(groups[blk])) == 1
    with pytest.raises(InputError, match="same number of runs"):
        st.Resampling(5, 10, groups=np.array([0, 0, 0, 1, 1]))
    with pytest.raises(InputError, match="one group per run"):
        st.Resampling(5, 10, groups=np.array([0, 1]))


def _simulate(rng, n_sources, n_runs, tau, sigma):
    effects = rng.normal(1.0, tau, n_sources)
    return (effects[:, None] + rng.normal(0.0, sigma, (n_sources, n_runs))).reshape(-1)


def test_nested_bootstrap_covers_the_mean_over_sources_and_the_flat_one_does_not():
    """Each source has its own effect, N(1, tau^2); runs add N(0, sigma^2). Over 200
    simulated studies of 10 sources x 20 runs, the nested interval should hold the mean
    effect 1 about 95 % of the time; the runs-only interval, blind to the spread between
    sources (tau = 1 against sigma / sqrt(20) = 0.22 per source), far less often."""
    rng = np.random.default_rng(11)
    groups = np.repeat(np.arange(10), 20)
    nested_hits = flat_hits = 0
    trials = 200
    for k in range(trials):
        v = _simulate(rng, 10, 20, tau=1.0, sigma=1.0)
        nested = st.Resampling(200, 1000, seed=k, groups=groups).estimate(st.mean_of(v))
        flat = st.Resampling(200, 1000, seed=k).estimate(st.mean_of(v))
        nested_hits += nested.contains(1.0)
        flat_hits += flat.contains(1.0)
        assert nested.method == st.NESTED
    assert 0.88 <= nested_hits / trials <= 0.995
    assert flat_hits / trials < 0.6


def test_probability_of_improvement_by_hand():
    a = np.array([3.0, 1.0, 2.0, 5.0])
    b = np.array([1.0, 1.0, 4.0, 0.0])  # wins, tie, loss, win
    ind = st.improvement_indicator(a, b)
    assert ind.tolist() == [1.0, 0.5, 0.0, 1.0]
    assert st.Resampling(4, 10).value(st.mean_of(ind)) == pytest.approx(2.5 / 4)


def test_holm_on_a_worked_example():
    """p = (0.01, 0.04, 0.03, 0.005), m = 4. Sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03,
    0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> running max 0.02, 0.03, 0.06, 0.06."""
    assert st.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert st.holm([None, 0.2, None]) == [None, 0.2, None]
    assert st.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])


@settings(max_examples=200, deadline=None)
@given(hs.lists(hs.floats(0.0, 1.0), min_size=1, max_size=12))
def test_holm_keeps_order_never_lowers_and_is_at_most_bonferroni(p):
    adj = st.holm(p)
    m = len(p)
    for pi, ai in zip(p, adj, strict=True):
        assert pi - 1e-12 <= ai <= min(1.0, m * pi) + 1e-12
    order = np.argsort(p, kind="stable")
    assert all(adj[i] <= adj[j] + 1e-12 for i, j in zip(order[:-1], order[1:], strict=True))


def test_t_p_value_against_scipy():
    rng = np.random.default_rng(2)
    d = rng.normal(0.3, 1.0, 30)
    assert st.t_p_value(d) == pytest.approx(stats.ttest_1samp(d, 0.0).pvalue)
    assert st.t_p_value(d, null=-0.5, side="greater") == pytest.approx(
        stats.ttest_1samp(d, -0.5, alternative="greater").pvalue)
    assert st.t_p_value(np.full(5, 2.0)) == 0.0
    assert st.t_p_value(np.zeros(5)) == 1.0


@settings(max_examples=200, deadline=None)
@given(hs.lists(hs.floats(-3, 3), min_size=3, max_size=30), hs.floats(0.01, 2.0))
def test_the_t_bound_and_the_noninferiority_p_value_agree(d, margin):
    """The verdict cannot depend on which of the two is read: the bound lies above -margin
    exactly when the one-sided p-value is below 0.05 (away from rounding at the edge)."""
    d = np.array(d)
    bound = st.t_lower_bound(d, 0.95)
    p = st.t_p_value(d, null=-margin, side="greater")
    if abs(bound + margin) > 1e-9 and not np.all(d == d[0]):
        assert (bound > -margin) == (p < 0.05)


def test_bootstrap_p_by_hand():
    # the z-test on the bootstrap's standard error: replicates of sd 1 around 2 -> 2 Phi(-2)
    reps = np.array([1.0, 3.0, 1.0, 3.0])  # sd (ddof 1) = 2 / sqrt(3)
    assert st.bootstrap_p(2.0, reps) == pytest.approx(2 * stats.norm.cdf(-2 / (2 / np.sqrt(3))))
    # it resolves what the tail count cannot: no resample near 0, p far below 1 / n
    far = np.random.default_rng(0).normal(10.0, 1.0, 1000)
    assert st.bootstrap_p(10.0, far) < 1e-10
    # infinite values (a time never reached): the tail count. 3 of 9 replicates <= 0:
    # below = 4/10, above = 7/10 -> p = 0.8
    inf_reps = np.array([-1, -2, 0, 1, 2, 3, 4, 5, np.inf])
    assert st.bootstrap_p(np.inf, inf_reps) == pytest.approx(0.8)
    assert st.bootstrap_p(1.0, np.array([np.nan, 1.0, np.inf])) == pytest.approx(2 / 3)
    assert st.bootstrap_p(0.0, np.zeros(5)) == 1.0


def test_format_p():
    assert st.format_p(4.27e-184) == "< 1e-10"
    assert st.format_p(0.0312) == "0.031"
    assert st.format_p(None) == "-"


def test_kaplan_meier_by_hand():
    """Times 2, 3, 3+, 5, 8+ (+ = censored). At 2: 5 at risk, 1 event -> S = 4/5. At 3: 4 at
    risk (the run censored at 3 still counts), 1 event -> 0.8 x 3/4 = 0.6. At 5: 2 at risk,
    1 event -> 0.3. The median is 5, the first time S falls to 1/2 or below."""
    t = np.array([2, 3, 3, 5, 8.0])
    e = np.array([1, 1, 0, 1, 0], bool)
    ev, s = st.kaplan_meier(t, e)
    np.testing.assert_array_equal(ev, [2, 3, 5])
    np.testing.assert_allclose(s, [0.8, 0.6, 0.3])
    assert st.km_median(t, e) == 5.0
    assert st.km_median_of(t, e)(np.arange(5)) == 5.0


def test_km_median_with_most_runs_censored_is_not_reached():
    t = np.array([4.0, 500, 500, 500])
    e = np.array([True, False, False, False])
    assert st.km_median(t, e) == np.inf
    # exactly half reached: S = 1/2 counts as reached
    t2, e2 = np.array([1.0, 2, 9, 9]), np.array([True, True, False, False])
    assert st.km_median(t2, e2) == 2.0 == st.km_median_of(t2, e2)(np.arange(4))[0]


@settings(max_examples=300, deadline=None)
@given(hs.lists(hs.tuples(hs.integers(1, 8), hs.booleans()), min_size=1, max_size=15))
def test_vectorised_km_median_equals_the_estimator(pairs):
    t = np.array([p[0] for p in pairs], dtype=float)
    e = np.array([p[1] for p in pairs])
    assert st.km_median_of(t, e)(np.arange(t.size))[0] == st.km_median(t, e)


@settings(max_examples=100, deadline=None)
@given(hs.lists(hs.integers(1, 20), min_size=1, max_size=15), hs.integers(1, 30))
def test_km_without_censoring_is_the_sample_median_from_below(times, end):
    """Censored only at the end: the KM median is the ceil(n/2)-th smallest event time."""
    t = np.array(times, dtype=float)
    e = t <= end
    t = np.where(e, t, end)
    k = (t.size + 1) // 2
    ev = np.sort(t[e])
    expected = ev[k - 1] if ev.size >= k else np.inf
    assert st.km_median(t, e) == expected


def test_first_reach_by_hand():
    """Window 2: run 1 [0, 0, 10, 10, 10] has moving means 0, 0, 5, 10, 10 and reaches 5 at
    episode 3; run 2 [0, 1, 1, 1, 1] never does: censored at the last episode."""
    x = np.array([[0, 0, 10, 10, 10.0], [0, 1, 1, 1, 1]])
    t, e = st.first_reach(x, 5.0, window=2)
    assert t.tolist() == [3.0, 5.0] and e.tolist() == [True, False]
    # window 1 is the raw return; the first episode counts alone
    t1, _ = st.first_reach(np.array([[6.0, 0, 0]]), 5.0, window=1)
    assert t1.tolist() == [1.0]
    # a window longer than the episodes: the mean so far
    t3, e3 = st.first_reach(np.array([[0.0, 9.0, 9.0]]), 5.0, window=10)
    assert t3.tolist() == [3.0] and e3.tolist() == [True]  # means 0, 4.5, 6
