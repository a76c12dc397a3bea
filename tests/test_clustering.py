"""BSAS / MBSAS with exact fuzzy representatives (SPEC 5) against hand values and tests/naive.py."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts._kernels import clustering as K
from fconcepts._kernels.distance import fuzzy_distance
from fconcepts.clustering import BSAS, NotFittedError, cluster_points
from fconcepts.errors import InputError
from naive import bsas as naive_bsas


def random_points(rng, n, m=6, scale=0.05):
    q = rng.normal(size=(n, m))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q, rng.exponential(scale, size=(n, m))


def run_kernel(q, u, w, order, eps, cap=None, two_pass=False, centre_unc=False, big=K.BIG,
               band=K.BAND):
    n = len(q)
    return K.bsas(np.asarray(q, float), np.asarray(u, float), np.asarray(w, float),
                  np.asarray(order, np.int64), eps, n if cap is None else cap, two_pass,
                  centre_unc, K.DELTA, big, band)


# ---- hand-worked small cases ------------------------------------------------------------------


def test_single_member_is_exact():
    q = np.array([[0.1, -0.2, 0.7]])
    u = np.array([[0.3, 0.0, 2.0]])
    b = BSAS(eps=0.5).fit(q, u)
    assert np.array_equal(b.centers_q_, q)  # not q * w / (u + delta) / (w / (u + delta))
    assert np.array_equal(b.centers_u_, np.zeros((1, 3)))
    assert b.n_clusters_ == 1 and b.labels_.tolist() == [0]


def test_two_members_by_hand():
    # u = 0 and 1: weights 1/delta and 1/(1 + delta) -> centre ~ the certain point.
    # Q = (0 / d + 1 / (1 + d)) / (1 / d + 1 / (1 + d)) = d / (1 + 2 d)
    # U = (|0 - Q| / 1 + |1 - Q| / 2) / 2
    q, u = np.array([[0.0], [1.0]]), np.array([[0.0], [1.0]])
    b = BSAS(eps=1.0).fit(q, u)
    d = 1e-9
    Q = d / (1 + 2 * d)
    assert b.labels_.tolist() == [0, 0]
    np.testing.assert_allclose(b.centers_q_, [[Q]], rtol=1e-9)
    np.testing.assert_allclose(b.centers_u_, [[(Q + (1 - Q) / 2) / 2]], rtol=1e-12)
    # spread+centre adds 1 / (1/d + 1/(1+d)) ~ d
    c = BSAS(eps=1.0, concept_uncertainty="spread+centre").fit(q, u)
    np.testing.assert_allclose(c.centers_u_, [[(Q + (1 - Q) / 2) / 2 + 1 / (1 / d + 1 / (1 + d))]],
                               rtol=1e-12)


def test_mbsas_reading_by_hand():
    """BSAS and MBSAS differ on three 1-d points 0, 0.9, 1.6 (u = 0, eps = 1).

    BSAS: 0 opens C0; d(0.9, C0) = 0.9 <= 1 joins: Q = 0.45, U = (0.45 + 0.45) / 2 = 0.45;
    d(1.6, C0) = 1.15 / 1.45 = 0.793 <= 1 joins. One cluster.
    MBSAS pass 1: 0 opens C0; d(0.9, founder 0) = 0.9, not opened; d(1.6, founder 0) = 1.6 > 1
    opens C1. Pass 2: d(0.9, C0) = 0.9 > d(0.9, C1) = 0.7, so 0.9 joins C1:
    Q = 1.25, U = (0.35 + 0.35) / 2 = 0.35.
    """
    q, u = np.array([[0.0], [0.9], [1.6]]), np.zeros((3, 1))
    b = BSAS(eps=1.0).fit(q, u)
    assert b.labels_.tolist() == [0, 0, 0]
    mb = BSAS(eps=1.0, algorithm="mbsas").fit(q, u)
    assert mb.labels_.tolist() == [0, 1, 1]
    np.testing.assert_allclose(mb.centers_q_, [[0.0], [1.25]], atol=1e-15)
    np.testing.assert_allclose(mb.centers_u_, [[0.0], [0.35]], atol=1e-15)


def test_cap_and_ties():
    q, u = np.array([[0.0], [10.0], [20.0]]), np.zeros((3, 1))
    assert BSAS(eps=1.0).fit(q, u).n_clusters_ == 3
    capped = BSAS(eps=1.0, max_clusters=2).fit(q, u)
    assert capped.n_clusters_ == 2 and capped.labels_.tolist() == [0, 1, 1]
    # 1.0 is equidistant from clusters 0 (at 0) and 1 (at 2): the lowest index wins.
    tie = BSAS(eps=0.5, max_clusters=2).fit([[0.0], [2.0], [1.0]], np.zeros((3, 1)))
    assert tie.labels_.tolist() == [0, 1, 0]


def test_nearest_distance_is_the_kernel_distance_bit_for_bit():
    rng = np.random.default_rng(2)
    q, u = random_points(rng, 30)
    cq, cu = random_points(rng, 7)
    for x in range(30):
        k, d = K._nearest(q, u, x, cq, cu, 7)
        ds = [fuzzy_distance(q[x], u[x], cq[j], cu[j]) for j in range(7)]
        assert d == ds[k] == min(ds) and k == ds.index(min(ds))


# ---- the public estimator ---------------------------------------------------------------------


def test_not_fitted():
    b = BSAS(eps=0.3)
    with pytest.raises(NotFittedError, match="not fitted"):
        _ = b.labels_
    assert not hasattr(b, "centers_q_")


@pytest.mark.parametrize("kwargs, words", [
    ({"eps": 0}, "eps must be a positive"), ({"eps": float("nan")}, "eps"),
    ({"eps": "x"}, "eps"), ({"eps": 0.3, "algorithm": "kmeans"}, "algorithm must be one of"),
    ({"eps": 0.3, "order": "random"}, "order must be one of"),
    ({"eps": 0.3, "seed": -1}, "seed"), ({"eps": 0.3, "max_clusters": 0}, "max_clusters"),
    ({"eps": 0.3, "concept_uncertainty": "x"}, "concept_uncertainty"),
])
def test_bad_options(kwargs, words):
    with pytest.raises(InputError, match=words):
        BSAS(**kwargs).fit(np.zeros((2, 2)), np.zeros((2, 2)))


def test_shuffle_is_seeded_and_reproducible():
    rng = np.random.default_rng(3)
    q, u = random_points(rng, 200)
    a = BSAS(eps=0.8, order="shuffle", seed=7).fit(q, u)
    b = BSAS(eps=0.8, order="shuffle", seed=7).fit(q, u)
    np.testing.assert_array_equal(a.labels_, b.labels_)
    np.testing.assert_array_equal(a.centers_q_, b.centers_q_)
    np.testing.assert_array_equal(a.order_, np.random.default_rng(7).permutation(200))
    c = BSAS(eps=0.8, order="shuffle", seed=8).fit(q, u)
    assert not np.array_equal(a.order_, c.order_)
    # the first point presented opens cluster 0
    assert a.labels_[a.order_[0]] == 0


# ---- against the naive reference --------------------------------------------------------------


@st.composite
def point_sets(draw, max_n=25):
    n = draw(st.integers(1, max_n))
    m = draw(st.integers(1, 4))
    coords = st.floats(-2, 2, allow_subnormal=False)
    q = draw(st.lists(st.lists(coords, min_size=m, max_size=m), min_size=n, max_size=n))
    u = draw(st.lists(st.lists(st.floats(0, 1, allow_subnormal=False), min_size=m, max_size=m),
                      min_size=n, max_size=n))
    w = draw(st.lists(st.sampled_from([1.0, 2.0, 0.5, 3.0]), min_size=n, max_size=n))
    order = draw(st.permutations(range(n)))
    return q, u, w, order


@settings(max_examples=80, deadline=None)
@given(point_sets(), st.floats(0.05, 2.0), st.booleans(), st.booleans(),
       st.one_of(st.none(), st.integers(1, 5)))
def test_kernel_equals_naive(pts, eps, two_pass, centre_unc, cap):
    q, u, w, order = pts
    labels, cq, cu = run_kernel(q, u, w, order, eps, cap, two_pass, centre_unc)
    nl, nq, nu = naive_bsas(q, u, w, order, eps, cap, two_pass, centre_unc)
    assert labels.tolist() == nl  # same sums in the same order: identical decisions
    np.testing.assert_array_equal(cq, np.array(nq).reshape(cq.shape))
    np.testing.assert_array_equal(cu, np.array(nu).reshape(cu.shape))


@settings(max_examples=25, deadline=None)
@given(point_sets(max_n=60), st.floats(0.2, 3.0), st.booleans(), st.booleans())
def test_incremental_spread_equals_full_recompute(pts, eps, two_pass, centre_unc):
    # big=1, band=4: every cluster of 2+ members uses the incremental eq. 12 and rebuilds often
    q, u, w, order = pts
    full = run_kernel(q, u, w, order, eps, None, two_pass, centre_unc, big=10**9)
    inc = run_kernel(q, u, w, order, eps, None, two_pass, centre_unc, big=1, band=4)
    assert full[0].tolist() == inc[0].tolist()
    np.testing.assert_array_equal(full[1], inc[1])
    np.testing.assert_allclose(inc[2], full[2], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("two_pass, eps", [(False, 1.2), (True, 1.5)])
def test_big_clusters_against_naive(two_pass, eps):
    # 400 points into a few clusters of more than BIG = 128 members: the incremental eq. 12.
    rng = np.random.default_rng(4)
    q, u = random_points(rng, 400, m=4)
    w = rng.integers(1, 4, 400).astype(float)
    order = rng.permutation(400)
    labels, cq, cu = run_kernel(q, u, w, order, eps, two_pass=two_pass)
    assert np.bincount(labels).max() > K.BIG
    nl, nq, nu = naive_bsas(q.tolist(), u.tolist(), w.tolist(), order.tolist(), eps,
                            two_pass=two_pass)
    assert labels.tolist() == nl
    np.testing.assert_allclose(cq, nq, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(cu, nu, rtol=1e-9, atol=1e-13)


# ---- invariants and edge cases ----------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(point_sets(max_n=40), st.floats(0.01, 3.0), st.sampled_from(["bsas", "mbsas"]),
       st.one_of(st.none(), st.integers(1, 6)))
def test_invariants(pts, eps, algorithm, cap):
    q, u, w, order = pts
    b = BSAS(eps=eps, algorithm=algorithm, max_clusters=cap).fit(q, u, w)
    k = b.n_clusters_
    assert b.labels_.shape == (len(q),) and set(b.labels_.tolist()) == set(range(k))
    assert k <= (cap or len(q))
    assert b.centers_q_.shape == b.centers_u_.shape == (k, len(q[0]))
    assert np.all(np.isfinite(b.centers_q_)) and np.all(b.centers_u_ >= 0)
    if algorithm == "bsas":
        # clusters are numbered in opening order (in MBSAS an early point may join a later one)
        first = b.labels_.tolist()
        assert [c for i, c in enumerate(first) if c not in first[:i]] == list(range(k))
    for c in range(k):
        assert_within_members(b.centers_q_[c], np.asarray(q)[b.labels_ == c])


def assert_within_members(centre, members):
    """Eq. 11 is a weighted mean: within the members' range, up to the rounding of its
    sequential sums (about n ulps for n members)."""
    slack = (4 + len(members)) * np.spacing(np.abs(members).max(0))
    assert np.all(centre >= members.min(0) - slack)
    assert np.all(centre <= members.max(0) + slack)


@pytest.mark.parametrize("q, u", [
    (np.array([[0.5]]), np.array([[0.1]])),  # one point, one action
    (np.tile([[0.3, -0.2]], (300, 1)), np.tile([[0.1, 0.0]], (300, 1))),  # all identical
    (np.array([[1e100, -1e100], [-1e100, 1e100], [1e-100, 1e-100]]), np.zeros((3, 2))),
    (np.array([[1e-300, 0.0], [0.0, 1e-300]]), np.array([[1e-300, 0.0], [0.0, 1e100]])),
    (np.random.default_rng(5).normal(size=(300, 3)), np.zeros((300, 3))),  # u = 0
    (np.repeat(np.random.default_rng(6).normal(size=(20, 3)), 15, axis=0),
     np.repeat(np.random.default_rng(7).random((20, 3)), 15, axis=0)),  # duplicates
])
@pytest.mark.parametrize("algorithm", ["bsas", "mbsas"])
def test_edge_inputs(q, u, algorithm):
    for eps in (1e-6, 0.5, 1e6):
        b = BSAS(eps=eps, algorithm=algorithm).fit(q, u)
        assert np.all(np.isfinite(b.centers_q_)) and np.all(np.isfinite(b.centers_u_))
        assert np.all(b.centers_u_ >= 0)
        for c in range(b.n_clusters_):
            assert_within_members(b.centers_q_[c], q[b.labels_ == c])
    if np.all(q == q[0]):
        assert b.n_clusters_ == 1
        np.testing.assert_allclose(b.centers_q_[0], q[0], rtol=1e-12)


def test_cluster_points_accepts_lists_of_order():
    labels, cq, cu = cluster_points(np.zeros((3, 2)), np.zeros((3, 2)), np.ones(3),
                                    np.array([2, 0, 1]), eps=0.1)
    assert labels.tolist() == [0, 0, 0] and cq.shape == (1, 2)
