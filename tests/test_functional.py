"""Functional points (SPEC 3, eq. 3, 6) and the fuzzy distance (SPEC 4, eq. 9-10, 14-15)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts._kernels.distance import fuzzy_distance
from fconcepts.errors import InputError
from fconcepts.functional import distance, distances_to, points_from_arrays, points_from_qtable

# ---- points from a Q-table --------------------------------------------------------------------


def test_qtable_normalises_and_drops():
    Q = np.array([[3.0, 4.0], [0.0, 0.0], [1.0, 0.0], [6.0, 8.0]])
    U = np.array([[5.0, 10.0], [1.0, 1.0], [2.0, 1000.0], [0.0, 1000.0]])
    C = np.array([[1, 2], [3, 0], [0, 0], [4, 0]])
    pts = points_from_qtable(Q, U, C)
    # state 1: L = 0; state 2: never visited. L(0) = 5, L(3) = 10.
    np.testing.assert_array_equal(pts.rows, [0, 3])
    np.testing.assert_array_equal(pts.dropped, [1, 2])
    assert pts.n_dropped == 2 and pts.n_input == 4 and pts.n_points == 2
    np.testing.assert_allclose(pts.q, [[0.6, 0.8], [0.6, 0.8]], rtol=0, atol=1e-15)
    # the untried action of state 3 keeps u = U0 / L = 1000 / 10
    np.testing.assert_allclose(pts.u, [[1.0, 2.0], [0.0, 100.0]], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(pts.weights, [1.0, 1.0])
    assert pts.unit_weights


@pytest.mark.parametrize("Q, U, C, words", [
    (np.ones((2, 3)), np.ones((2, 2)), np.ones((2, 3)), "same shape"),
    (np.array([[np.nan, 1.0]]), np.ones((1, 2)), np.ones((1, 2)), "Q must be finite"),
    (np.ones((1, 2)), -np.ones((1, 2)), np.ones((1, 2)), "U must be >= 0"),
    (np.ones((1, 2)), np.ones((1, 2)), np.zeros((1, 2)), "no functional point"),
    (np.ones(3), np.ones(3), np.ones(3), "2-d"),
])
def test_qtable_errors(Q, U, C, words):
    with pytest.raises(InputError, match=words):
        points_from_qtable(Q, U, C)


# ---- points given as arrays -------------------------------------------------------------------


def test_arrays_taken_as_given():
    q = [[0.1, 0.3, -0.5], [2.0, 0.0, 0.0]]
    pts = points_from_arrays(q, np.zeros((2, 3)), weights=[1.0, 2.5])
    np.testing.assert_array_equal(pts.q, q)  # not normalised
    np.testing.assert_array_equal(pts.rows, [0, 1])
    assert pts.n_dropped == 0 and not pts.unit_weights


@pytest.mark.parametrize("q, u, w, words", [
    (np.ones((2, 3)), np.ones((3, 3)), None, "same shape"),
    (np.ones((2, 3)), np.full((2, 3), -0.1), None, "u must be >= 0"),
    (np.full((2, 3), np.inf), np.ones((2, 3)), None, "q must be finite"),
    (np.ones((2, 3)), np.ones((2, 3)), [1.0], "weights must have shape"),
    (np.ones((2, 3)), np.ones((2, 3)), [1.0, 0.0], "weights must be positive"),
    (np.ones((2, 3)), np.ones((2, 3)), [1.0, np.nan], "weights must be finite"),
    (np.full((1, 2), 1e200), np.ones((1, 2)), None, "rescale"),
    ([["a", "b"]], np.ones((1, 2)), None, "numeric"),
    (np.ones((0, 3)), np.ones((0, 3)), None, "at least one row"),
])
def test_arrays_errors(q, u, w, words):
    with pytest.raises(InputError, match=words):
        points_from_arrays(q, u, w)


# ---- distance ---------------------------------------------------------------------------------


def test_distance_by_hand():
    # d_1 = 0.2 / (1.25 * 1.0) = 0.16, d_2 = 0.1 / (1.2 * 1.0), d_3 = 0.2 / (1.1 * 1.0)
    d = distance([-0.1, 0.2, -0.3], [0.25, 0.2, 0.1], [0.1, 0.3, -0.5], [0, 0, 0])
    assert d == pytest.approx(math.sqrt(0.16**2 + (0.1 / 1.2) ** 2 + (0.2 / 1.1) ** 2), rel=1e-15)


def test_distance_validation():
    with pytest.raises(InputError, match="one shape"):
        distance([0, 1], [0, 0], [0, 1, 2], [0, 0, 0])
    with pytest.raises(InputError, match=">= 0"):
        distance([0], [-1], [0], [0])


def test_distances_to_matches_distance():
    rng = np.random.default_rng(1)
    cq, cu = rng.normal(size=(20, 4)), rng.random((20, 4))
    q, u = rng.normal(size=4), rng.random(4)
    got = distances_to(q, u, cq, cu)
    want = [distance(q, u, cq[j], cu[j]) for j in range(20)]
    np.testing.assert_allclose(got, want, rtol=1e-14)
    assert distance(q, u, cq[0], cu[0]) == fuzzy_distance(q, u, cq[0], cu[0])


# The paper's four properties (section 4). Strict inequalities are generated on a grid of
# multiples of 1/100: with arbitrary floats, adjacent values can round to equal quotients
# (and gaps of 1e-200 square to 0), which is float rounding, not the formula.
grid_q = st.integers(-1000, 1000).map(lambda k: k / 100)
grid_u = st.integers(0, 1000).map(lambda k: k / 100)
any_q = st.floats(-1e6, 1e6)
any_u = st.floats(0, 1e6)


def vec(elems, m):
    return st.lists(elems, min_size=m, max_size=m)


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 5).flatmap(lambda m: st.tuples(vec(any_q, m), vec(any_u, m),
                                                     vec(any_q, m), vec(any_u, m))))
def test_property_symmetry(f):
    q1, u1, q2, u2 = f
    assert distance(q1, u1, q2, u2) == distance(q2, u2, q1, u1)


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 5).flatmap(lambda m: st.tuples(vec(grid_q, m), vec(grid_u, m),
                                                     vec(grid_q, m), vec(grid_u, m))))
def test_property_zero_iff_equal_centres(f):
    q1, u1, q2, u2 = f
    assert (distance(q1, u1, q2, u2) == 0.0) == (q1 == q2)
    assert distance(q1, u1, q1, u2) == 0.0  # whatever the uncertainties


@settings(max_examples=150, deadline=None)
@given(grid_q, grid_u, grid_u, st.integers(1, 500).map(lambda k: k / 100),
       st.integers(1, 500).map(lambda k: k / 100), st.booleans())
def test_property_monotone_in_centre_gap(q, u, u2, gap, extra, sign):
    # |q - q'| < |q - q''| with u' = u''  =>  d(f, f') < d(f, f'')
    s = 1.0 if sign else -1.0
    near = distance([q], [u], [q + s * gap], [u2])
    far = distance([q], [u], [q - s * (gap + extra)], [u2])
    assert near < far


@settings(max_examples=150, deadline=None)
@given(grid_q, grid_u, st.integers(1, 500).map(lambda k: k / 100), grid_u,
       st.integers(1, 500).map(lambda k: k / 100))
def test_property_decreasing_in_uncertainty(q, u, gap, u_low, more):
    # |q - q'| = |q - q''| with u' < u''  =>  d(f, f') > d(f, f'')
    certain = distance([q], [u], [q + gap], [u_low])
    uncertain = distance([q], [u], [q - gap], [u_low + more])
    assert certain > uncertain


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 5).flatmap(lambda m: st.tuples(vec(grid_q, m), vec(grid_u, m),
                                                     vec(grid_q, m), vec(grid_u, m))),
       st.integers(0, 4), st.integers(1, 300).map(lambda k: k / 100))
def test_property_whole_vector_monotone(f, i, more):
    # Widening one coordinate's gap (others fixed) strictly increases d; raising one u of the
    # second point (same gaps) never increases it.
    q1, u1, q2, u2 = f
    i %= len(q1)
    wider = list(q2)
    wider[i] = q1[i] + (abs(q2[i] - q1[i]) + more)
    assert distance(q1, u1, wider, u2) > distance(q1, u1, q2, u2)
    fuzzier = list(u2)
    fuzzier[i] += more
    assert distance(q1, u1, q2, fuzzier) <= distance(q1, u1, q2, u2)
