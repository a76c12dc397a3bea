"""The paper's lookup (eq. 14, 15; ``fconcepts._kernels.advice.nearest_concept``) equals the
plain loop of :func:`fconcepts.reference.nearest` bit for bit, for every number of actions
(each combination of its passes of six, three, two and one actions), on one level among
others, with and without its padding columns, on points and concepts made to tie; and its
integer reductions find the first least entry as the plain loop does, NaN and infinities
included (issue 14)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts import reference
from fconcepts._kernels.advice import PAD, _first_min, nearest_concept
from fconcepts.transfer import concept_blocks

# a few values, so that equal terms, equal sums and ties between concepts are frequent
GRID = np.array([-1.0, -0.5, 0.0, 0.1, 0.3, 1 / 3, 0.5, 0.7, 1.0])


def concepts(rng, n, m, grid):
    """Centres and uncertainties of ``n`` concepts (``grid``: values drawn from GRID)."""
    if grid:
        cq = rng.choice(GRID, (n, m))
        cu = rng.choice(np.array([0.0, 0.0, 0.5, 1.0, 3.0]), (n, m))
    else:
        cq = rng.uniform(-1, 1, (n, m))
        cu = np.where(rng.random((n, m)) < 0.6, 0.0, rng.exponential(0.3, (n, m)))
    if n > 2:
        cq[n - 1], cu[n - 1] = cq[n // 2], cu[n // 2]  # an exact duplicate: a tie
    return cq, cu


def lookup(q, u, lo, hi, cq, cu, scratch=None):
    """The kernel's nearest concept among rows ``lo:hi``, taken as one level of the blocks
    the advice bundle holds (:func:`fconcepts.transfer.concept_blocks`)."""
    centers, blocks = concept_blocks(cq, cu, np.array([0, lo, hi, len(cq)]))
    width = (blocks[2] - blocks[1]) // (2 * cq.shape[1])
    dist = np.empty(width if scratch is None else scratch)
    return nearest_concept(np.asarray(q, dtype=float), 1.0 / (np.asarray(u) + 1.0), lo, hi,
                           blocks[1], width, centers, dist)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 14), n=st.integers(1, 40),
       first=st.integers(1, 5), grid=st.booleans(), short=st.booleans())
def test_nearest_concept_equals_the_plain_loop(seed, m, n, first, grid, short):
    """``short``: scratch of exactly n entries (the padding columns are then not summed).
    Up to 14 actions: a second pass of six adds to the first's sums."""
    rng = np.random.default_rng(seed)
    cq, cu = concepts(rng, first + n + 3, m, grid)
    lo, hi = first, first + n
    for _ in range(5):
        if grid:
            q = rng.choice(GRID, m)
            u = rng.choice(np.array([0.0, 0.5, 1000.0]), m)
        else:
            q = cq[rng.integers(lo, hi)] + rng.normal(0, 1e-3, m) * (rng.random(m) < 0.5)
            u = rng.exponential(1.0, m)
        got = lookup(q, u, lo, hi, cq, cu, n if short else None)
        want = reference.nearest(list(q), list(u), range(lo, hi), cq, cu)
        assert got == want


@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 6, 7, 8, 12])
def test_a_tie_goes_to_the_lowest_row_for_every_number_of_actions(m):
    cq = np.tile(np.linspace(-1, 1, m), (20, 1))
    cq[3] += 0.5  # rows 0-2 and 4-19 all tie; row 3 is farther
    q, u = np.linspace(-1, 1, m), np.zeros(m)
    assert lookup(q, u, 2, 20, cq, np.zeros_like(cq)) == 2
    assert lookup(q, u, 3, 20, cq, np.zeros_like(cq)) == 4


def plain_first_min(d):
    best, best_d = 0, np.inf
    for j, x in enumerate(d):
        if x < best_d:
            best, best_d = j, x
    return best


@pytest.mark.parametrize("entries", [
    [3.0, 1.0, 2.0, 1.0],
    [np.inf, np.inf],
    [np.nan, 2.0, np.nan, 1.0, 1.0],
    [-np.nan, 5.0, 4.0],  # a NaN with its sign bit set: negative as an integer
    [np.nan, np.inf, np.nan],
    [-0.0, 0.0, 1.0],  # no sum of squares is -0.0, but the reductions must not be fooled
    [0.0, -0.0],
    [5e-324, 0.0, 5e-324],
    [np.inf, 1e308, np.nan],
])
def test_first_min_is_the_plain_loop_on_any_entries(entries):
    d = np.array(entries + [7.0] * PAD)  # the entries after n are never read
    assert _first_min(d, len(entries)) == plain_first_min(entries)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0.0, 1e-300, 0.25, 0.5, 1.0, 2.0, np.inf, np.nan]),
                min_size=1, max_size=30))
def test_first_min_is_the_plain_loop_on_drawn_entries(entries):
    assert _first_min(np.array(entries), len(entries)) == plain_first_min(entries)


@pytest.mark.parametrize("m", [3, 4, 5, 6, 7, 8, 9])  # with two, both orders agree
def test_the_sums_round_in_action_order(m):
    """Concepts whose terms are permutations of each other have the same exact distance; the
    rounded sums, added in action order, tell them apart by an ulp or so: the kernel must pick
    the one the plain loop picks (an addition in another order would not)."""
    rng = np.random.default_rng(m)
    hits = 0
    for _ in range(60):
        v = rng.uniform(0.1, 1.0, m) * 10.0 ** rng.integers(-3, 1, m)
        cq = np.array([rng.permutation(v) for _ in range(24)])
        cu = np.zeros_like(cq)
        q, u = np.zeros(m), np.zeros(m)
        want = reference.nearest(list(q), list(u), range(24), cq, cu)
        assert lookup(q, u, 0, 24, cq, cu) == want
        hits += want != 0  # the order of the additions decided
    assert hits > 0
