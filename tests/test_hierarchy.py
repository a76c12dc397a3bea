"""The hierarchy (SPEC 6): the paper's Example 5.1 by hand, invariants, and tests/naive.py."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts.errors import InputError
from fconcepts.functional import distances_to, points_from_arrays, points_from_qtable
from fconcepts.hierarchy import Hierarchy, _most_compact, check_thresholds
from naive import hierarchy as naive_hierarchy

# The paper's Example 5.1 (section 5).
Q51 = np.array([[0.1, 0.3, -0.5], [-0.6, -0.3, -0.1], [0.3, 0.5, 0.1], [-0.1, 0.2, -0.3],
                [0.2, 0.7, -0.1]])
U51 = np.array([[0.05, 0.1, 0.07], [0.12, 0.19, 0.2], [0.1, 0.05, 0.05], [0.25, 0.2, 0.1],
                [0.1, 0.1, 0.3]])
EPS51 = [0.3, 0.5, 0.7]
# Hand values neglect delta = 1e-9 in eq. 11, which moves the centres by less than 1e-9.
TOL = 2e-9

# Level 1, worked in the docstring of test_example_5_1.
C0_Q = [1 / 15, 4 / 15, -71 / 170]
C0_U = [((1 / 30) / 1.05 + (1 / 6) / 1.25) / 2, ((1 / 30) / 1.1 + (1 / 15) / 1.2) / 2,
        ((14 / 170) / 1.07 + (20 / 170) / 1.1) / 2]
C1_Q = [-0.6, -0.3, -0.1]
C2_Q = [0.25, 17 / 30, 1 / 14]
C2_U = [0.05 / 1.1, ((1 / 15) / 1.05 + (2 / 15) / 1.1) / 2,
        ((0.4 / 14) / 1.05 + (2.4 / 14) / 1.3) / 2]
# Level 3: E0 = {D0, D2}, both U = 0 and weight 2: the plain mean, U = half the gap.
E0_Q = [(1 / 15 + 0.25) / 2, (4 / 15 + 17 / 30) / 2, (-71 / 170 + 1 / 14) / 2]
E0_U = [(0.25 - 1 / 15) / 2, (17 / 30 - 4 / 15) / 2, (1 / 14 + 71 / 170) / 2]


def close(a, b):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=TOL)


def test_example_5_1():
    """Example 5.1, thresholds 0.3, 0.5, 0.7, given order, BSAS, action_values inherit.

    Level 1 (eps 0.3); d is eq. 9-10; a one-member cluster has centre q and U = 0.
    - f1 opens C0: Q = (0.1, 0.3, -0.5), U = 0.
    - f2: d(f2, C0) = sqrt((0.7/1.12)^2 + (0.6/1.19)^2 + (0.4/1.2)^2)
      = sqrt(0.390625 + 0.254220 + 0.111111) = 0.8695 > 0.3: opens C1 = {f2}.
    - f3: d(f3, C0) = sqrt((0.2/1.1)^2 + (0.2/1.05)^2 + (0.6/1.05)^2) = 0.6292,
      d(f3, C1) = sqrt((0.9/1.1)^2 + (0.8/1.05)^2 + (0.2/1.05)^2) = 1.1341; both > 0.3: opens C2.
    - f4: d(f4, C0) = sqrt((0.2/1.25)^2 + (0.1/1.2)^2 + (0.2/1.1)^2)
      = sqrt(0.0256 + 0.006944 + 0.033058) = 0.2561, d(f4, C1) = 0.6055, d(f4, C2) = 0.5451;
      nearest C0, 0.2561 <= 0.3: joins C0 = {f1, f4}.
      Eq. 11 (weights 1/u): Q_1 = (0.1*20 - 0.1*4) / 24 = 1/15 = 0.066667,
      Q_2 = (0.3*10 + 0.2*5) / 15 = 4/15 = 0.266667,
      Q_3 = (-0.5*100/7 - 0.3*10) / (100/7 + 10) = -71/170 = -0.417647.
      Eq. 12: U_1 = ((1/30)/1.05 + (1/6)/1.25) / 2 = (0.031746 + 0.133333) / 2 = 0.082540,
      U_2 = ((1/30)/1.1 + (1/15)/1.2) / 2 = (0.030303 + 0.055556) / 2 = 0.042929,
      U_3 = ((14/170)/1.07 + (20/170)/1.1) / 2 = (0.076965 + 0.106952) / 2 = 0.091959.
    - f5: d(f5, C0) = sqrt((0.133333/(1.1*1.082540))^2 + (0.433333/(1.1*1.042929))^2
      + (0.317647/(1.3*1.091959))^2) = sqrt(0.012538 + 0.142675 + 0.050072) = 0.4531,
      d(f5, C1) = sqrt((0.8/1.1)^2 + (1.0/1.1)^2 + 0) = 1.1642,
      d(f5, C2) = sqrt((0.1/1.1)^2 + (0.2/1.1)^2 + (0.2/1.3)^2) = 0.2549;
      nearest C2, 0.2549 <= 0.3: joins C2 = {f3, f5}.
      Eq. 11: Q_1 = 0.25 (equal u), Q_2 = (0.5*20 + 0.7*10) / 30 = 17/30 = 0.566667,
      Q_3 = (0.1*20 - 0.1*10/3) / (20 + 10/3) = 1/14 = 0.071429.
      Eq. 12: U_1 = (0.05/1.1 + 0.05/1.1) / 2 = 0.045455,
      U_2 = ((1/15)/1.05 + (2/15)/1.1) / 2 = 0.092352,
      U_3 = ((0.4/14)/1.05 + (2.4/14)/1.3) / 2 = 0.079540.
    Level 1: C0 = {f1, f4} (w 2), C1 = {f2} (w 1), C2 = {f3, f5} (w 2); action_values = centres.

    Level 2 (eps 0.5) clusters C0, C1, C2 as points (Q_FC, U_FC), weights 2, 1, 2:
    C0 opens D0 (U = 0); d(C1, D0) = 0.9308 > 0.5 opens D1; d(C2, D0) = 0.5581,
    d(C2, D1) = 1.1471, both > 0.5: opens D2. Nothing merges; the level is kept (SPEC 6):
    D_k = {C_k}, centre Q_Ck, U = 0, action_values those of C_k.

    Level 3 (eps 0.7): D0 opens E0; d(D1, E0) = 0.9308 > 0.7 opens E1;
    d(D2, E0) = sqrt(0.183333^2 + 0.3^2 + 0.489076^2) = 0.6023 <= 0.7 (d(D2, E1) = 1.2260):
    E0 = {D0, D2}. Both have U = 0 and weight 2, so eq. 11 is the plain mean and eq. 12 half the
    gap. action_values of E0: D0 and D2 are equally compact (mean U = 0), the lowest id wins: D0's,
    i.e. C0's centre. E1 = {D1}. H = 3; the top concept is E0 (4 states).
    """
    h = Hierarchy.build((Q51, U51), EPS51)
    assert h.n_levels == 3 and h.counts() == [3, 3, 2]
    assert [lev.eps for lev in h.levels] == EPS51
    l1, l2, l3 = h.levels
    # level 1
    assert [c.children.tolist() for c in l1.concepts] == [[0, 3], [1], [2, 4]]
    assert [c.states.tolist() for c in l1.concepts] == [[0, 3], [1], [2, 4]]
    assert [c.weight for c in l1.concepts] == [2, 1, 2]
    close(l1.center_q, [C0_Q, C1_Q, C2_Q])
    close(l1.center_u, [C0_U, [0, 0, 0], C2_U])
    assert np.array_equal(l1.concepts[1].center_q, Q51[1])  # single member: exactly q
    assert np.array_equal(l1.concepts[1].center_u, np.zeros(3))
    np.testing.assert_array_equal(l1.action_values, l1.center_q)
    # level 2: nothing merges
    assert [c.children.tolist() for c in l2.concepts] == [[0], [1], [2]]
    assert [c.states.tolist() for c in l2.concepts] == [[0, 3], [1], [2, 4]]
    np.testing.assert_array_equal(l2.center_q, l1.center_q)
    np.testing.assert_array_equal(l2.center_u, np.zeros((3, 3)))
    np.testing.assert_array_equal(l2.action_values, l1.action_values)
    # level 3
    assert [c.children.tolist() for c in l3.concepts] == [[0, 2], [1]]
    assert [c.states.tolist() for c in l3.concepts] == [[0, 2, 3, 4], [1]]
    assert [c.weight for c in l3.concepts] == [4, 1]
    close(l3.center_q, [E0_Q, C1_Q])
    close(l3.center_u, [E0_U, [0, 0, 0]])
    close(l3.action_values, [C0_Q, C1_Q])
    assert h.top_concept().id == 0
    arrays = h.to_arrays()
    assert arrays.level_offsets.tolist() == [0, 3, 6, 8] and arrays.top == 6


def test_example_5_1_options():
    """MBSAS: pass 1 opens C0 (f1), C1 (f2), C2 (f3) as BSAS does; f4 (0.2561 from founder f1)
    and f5 (0.4849 from f1, 0.2549 from f3) open nothing. Pass 2: f4 joins C0, then f5 (0.4531
    from the updated C0, 0.2549 from C2) joins C2: the same hierarchy.
    skip_unmerged: level 2 (eps 0.5) merges nothing and is skipped; eps 0.7 then clusters
    C0, C1, C2 themselves, merging C0 and C2 (H = 2).
    action_values centre: E0's action_values are its centre.
    """
    base = Hierarchy.build((Q51, U51), EPS51)
    mb = Hierarchy.build((Q51, U51), EPS51, algorithm="mbsas")
    for a, b in zip(base.levels, mb.levels, strict=True):
        np.testing.assert_array_equal(a.center_q, b.center_q)
        np.testing.assert_array_equal(a.center_u, b.center_u)
    sk = Hierarchy.build((Q51, U51), EPS51, skip_unmerged=True)
    assert sk.counts() == [3, 2] and [lev.eps for lev in sk.levels] == [0.3, 0.7]
    assert [c.children.tolist() for c in sk.levels[1].concepts] == [[0, 2], [1]]
    ce = Hierarchy.build((Q51, U51), EPS51, action_values="centre")
    close(ce.levels[2].action_values, [E0_Q, C1_Q])
    # spread+centre: U adds 1 / sum(1/u): C0, action 1: 0.082540 + 1/(20 + 4); C1: u_f2
    sc = Hierarchy.build((Q51, U51), EPS51, concept_uncertainty="spread+centre")
    close(sc.levels[0].concepts[0].center_u[0], C0_U[0] + 1 / 24)
    close(sc.levels[0].concepts[1].center_u, U51[1])


def test_example_5_1_against_naive():
    for kwargs in ({}, {"two_pass": True}, {"centre_unc": True}, {"inherit": False}):
        ref = naive_hierarchy(Q51, U51, EPS51, **kwargs)
        h = Hierarchy.build((Q51, U51), EPS51,
                            algorithm="mbsas" if kwargs.get("two_pass") else "bsas",
                            concept_uncertainty="spread+centre" if kwargs.get("centre_unc")
                            else "spread",
                            action_values="inherit" if kwargs.get("inherit", True) else "centre")
        assert_matches_naive(h, ref)


def assert_matches_naive(h, ref):
    assert h.counts() == [len(lev) for lev in ref]
    for lev, rl in zip(h.levels, ref, strict=True):
        for c, rc in zip(lev.concepts, rl, strict=True):
            assert c.children.tolist() == rc["children"]
            assert c.states.tolist() == rc["states"]
            assert c.weight == rc["weight"]
            np.testing.assert_allclose(c.center_q, rc["center_q"], rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(c.center_u, rc["center_u"], rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(c.action_values, rc["action_values"], rtol=1e-13,
                                       atol=1e-15)


# ---- invariants (hypothesis) ------------------------------------------------------------------


@st.composite
def problems(draw):
    n = draw(st.integers(1, 30))
    m = draw(st.integers(1, 4))
    rows = st.lists(st.floats(-1, 1, allow_subnormal=False), min_size=m, max_size=m)
    q = np.array(draw(st.lists(rows, min_size=n, max_size=n)))
    u = np.array(draw(st.lists(st.lists(st.floats(0, 0.5, allow_subnormal=False), min_size=m,
                                        max_size=m), min_size=n, max_size=n)))
    eps = sorted(set(draw(st.lists(st.floats(0.01, 3.0), min_size=1, max_size=6))))
    return q, u, eps


def check_invariants(h, n_points, rows, n_thresholds, skip=False):
    assert 1 <= h.n_levels <= n_thresholds
    counts = h.counts()
    assert all(b <= a for a, b in zip(counts, counts[1:], strict=False))  # levels never grow
    assert all(counts[i] > 1 for i in range(len(counts) - 1))  # stops only at one concept
    if counts[-1] > 1 and not skip:
        assert h.n_levels == n_thresholds
    below = n_points
    for lev in h.levels:
        # states partition the points; children partition the level below
        states = np.concatenate([c.states for c in lev.concepts])
        assert sorted(states.tolist()) == sorted(rows)
        kids = np.concatenate([c.children for c in lev.concepts])
        want = sorted(rows) if lev.level == 1 else list(range(below))
        assert sorted(kids.tolist()) == want
        for c in lev.concepts:
            assert c.weight == len(c.states)
            assert np.all(np.diff(c.states) > 0) and np.all(np.diff(c.children) > 0)
            if lev.level > 1:
                sub = np.concatenate([h.levels[lev.level - 2].concepts[i].states
                                      for i in c.children])
                assert sorted(sub.tolist()) == c.states.tolist()
        below = lev.n_concepts
    top = h.top_concept()
    assert top.weight == max(c.weight for c in h.levels[-1].concepts)


@settings(max_examples=60, deadline=None)
@given(problems(), st.sampled_from(["bsas", "mbsas"]), st.booleans(), st.booleans())
def test_hierarchy_invariants(prob, algorithm, skip, shuffle):
    q, u, eps = prob
    kwargs = {"algorithm": algorithm, "skip_unmerged": skip,
              "order": "shuffle" if shuffle else "given", "seed": 5}
    h = Hierarchy.build((q, u), eps, **kwargs)
    check_invariants(h, len(q), list(range(len(q))), len(eps), skip)
    again = Hierarchy.build((q, u), eps, **kwargs)  # reproducible, shuffled or not
    for a, b in zip(h.levels, again.levels, strict=True):
        np.testing.assert_array_equal(a.center_q, b.center_q)
        assert [c.children.tolist() for c in a.concepts] == \
            [c.children.tolist() for c in b.concepts]


@settings(max_examples=40, deadline=None)
@given(problems(), st.booleans(), st.booleans(), st.booleans())
def test_hierarchy_equals_naive(prob, two_pass, centre_unc, shuffle):
    q, u, eps = prob
    h = Hierarchy.build((q, u), eps, algorithm="mbsas" if two_pass else "bsas",
                        concept_uncertainty="spread+centre" if centre_unc else "spread",
                        order="shuffle" if shuffle else "given", seed=11)
    orders = None
    if shuffle:  # one permutation per level from one generator
        rng = np.random.default_rng(11)
        orders, n = [], len(q)
        for lev in h.levels:
            orders.append(rng.permutation(n))
            n = lev.n_concepts
    ref = naive_hierarchy(q, u, eps[:h.n_levels], orders=orders, two_pass=two_pass,
                          centre_unc=centre_unc)
    assert_matches_naive(h, ref)


def test_from_qtable_uses_state_ids():
    rng = np.random.default_rng(8)
    Q, U, C = rng.normal(size=(40, 4)), rng.random((40, 4)), rng.integers(0, 3, (40, 4))
    C[[3, 17, 29]] = 0
    Q[5] = 0.0
    pts = points_from_qtable(Q, U, C)
    h = Hierarchy.build(pts, [0.2, 0.5, 0.9, 1.5])
    check_invariants(h, pts.n_points, pts.rows.tolist(), 4)
    covered = np.concatenate([c.states for c in h.levels[0].concepts])
    assert not set(covered.tolist()) & {3, 5, 17, 29}
    assert h.metadata["n_dropped"] == pts.n_dropped == 4


def test_given_weights_sum_up():
    h = Hierarchy.build((Q51, U51, [1, 2, 3, 4, 5]), EPS51)
    assert [c.weight for c in h.levels[0].concepts] == [1 + 4, 2, 3 + 5]
    assert h.metadata["point_weights"] == "given"


@pytest.mark.parametrize("q, u", [
    (np.array([[0.5]]), np.array([[0.0]])),  # one point, one action
    (np.tile([[0.2, 0.4]], (50, 1)), np.zeros((50, 2))),  # identical points, u = 0
    (np.array([[1e90, 1.0], [-1e90, 2.0], [1e-90, 0.0]]), np.ones((3, 2))),
])
def test_edge_hierarchies(q, u):
    h = Hierarchy.build((q, u), [1e-3, 0.1, 10.0])
    check_invariants(h, len(q), list(range(len(q))), 3)
    assert all(np.all(np.isfinite(lev.center_q)) for lev in h.levels)


# ---- queries ----------------------------------------------------------------------------------


def test_nearest_and_ties():
    h = Hierarchy.build((Q51, U51), EPS51)
    rng = np.random.default_rng(9)
    for _ in range(20):
        q, u = rng.normal(size=3), rng.random(3)
        for lev in h.levels:
            d = distances_to(q, u, lev.center_q, lev.center_u)
            assert h.nearest(lev.level, q, u) == int(np.argmin(d))
    # a point exactly between two concepts ties to the lowest id
    two = Hierarchy.build((np.array([[0.0, 1.0], [1.0, 0.0]]), np.zeros((2, 2))), [0.1])
    assert two.nearest(1, [0.5, 0.5], [0.0, 0.0]) == 0
    with pytest.raises(InputError, match="level must be"):
        h.nearest(4, np.zeros(3), np.zeros(3))
    with pytest.raises(InputError, match="shape"):
        h.nearest(1, [0.0, 1.0], [0.0, 0.0])


def test_most_compact_tie_rule():
    means = np.array([0.5, 0.2, 0.2 + 5e-13, 0.1 + 2e-12, 0.1])
    assert _most_compact(np.array([0, 1, 2]), means) == 1
    assert _most_compact(np.array([2, 1]), means) == 1  # within 1e-12: the lowest id
    assert _most_compact(np.array([3, 4]), means) == 4  # 2e-12 apart: no tie


def test_to_arrays_layout():
    rng = np.random.default_rng(10)
    q = rng.normal(size=(60, 3))
    h = Hierarchy.build(points_from_arrays(q, rng.random((60, 3)) * 0.1), [0.3, 0.6, 1.0, 2.0])
    a = h.to_arrays()
    assert a.level_offsets[0] == 0 and a.level_offsets[-1] == len(a.center_q)
    assert len(a.level_offsets) == h.n_levels + 1
    for lev in h.levels:
        lo, hi = a.level_offsets[lev.level - 1], a.level_offsets[lev.level]
        np.testing.assert_array_equal(a.center_q[lo:hi], lev.center_q)
        np.testing.assert_array_equal(a.center_u[lo:hi], lev.center_u)
        np.testing.assert_array_equal(a.action_values[lo:hi], lev.action_values)
    np.testing.assert_array_equal(a.action_values[a.top], h.top_concept().action_values)
    assert a.center_q.dtype == np.float64 and a.level_offsets.dtype == np.int64


@pytest.mark.parametrize("bad, words", [
    ([], "must not be empty"), ([0.3, 0.3], "strictly increasing"),
    ([0.5, 0.3], "strictly increasing"), ([-0.1], "positive"), ([float("nan")], "positive"),
    ("0.3", "list of numbers"), (0.3, "list of numbers"), (["a"], "thresholds\\[0\\]"),
])
def test_threshold_validation(bad, words):
    with pytest.raises(InputError, match=words):
        check_thresholds(bad)
    with pytest.raises(InputError, match=words):
        Hierarchy.build((Q51, U51), bad)


def test_bad_build_options():
    with pytest.raises(InputError, match="action_values"):
        Hierarchy.build((Q51, U51), EPS51, action_values="mean")
    with pytest.raises(InputError, match="tuple"):
        Hierarchy.build(Q51, EPS51)
