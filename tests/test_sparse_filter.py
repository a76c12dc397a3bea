"""The sparse localisation filter (issue 14, :mod:`fconcepts._kernels.sparse_filter`): a
hand-worked example, the exactness of its emission's closed form, its invariants, the readers
of its belief against the belief written out densely, and its input errors. The whole learning
loop with it is checked bit for bit against the plain-Python reference in
``tests/test_reference_identification.py``."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts import identification as ident
from fconcepts._kernels import bundles as kb
from fconcepts._kernels.hypothesis import (
    sparse_carry,
    sparse_follow,
    sparse_hypothesis,
    sparse_pick,
    sparse_sample,
)
from fconcepts._kernels.sparse_filter import (
    sparse_confidence,
    sparse_model,
    sparse_resume,
    sparse_start,
    sparse_step,
    sparse_values,
)
from fconcepts.errors import InputError
from fconcepts.reference_sparse import SparseFilter
from small_models import models, source_model


def _filter(loc, n_ids):
    """The kernel's pieces for ``loc``: its bundle, a fresh run state, a belief, the model."""
    m = loc.model.n_actions
    ib = loc.kernel_bundle(m)
    state = loc.start_state(n_ids, m)
    sb = kb.sparse_belief(loc.n_source_states)
    return ib, state, sb, sparse_model(ib, state)


def _dense(sb, ib):
    """The belief written out: ``w`` on its list, plus the floor times the prior."""
    b = ib.prior * sb.lam[0]
    b[sb.x[:sb.n[0]]] += sb.w[:sb.n[0]]
    return b


def _listed(sb):
    return {int(x): float(w) for x, w in zip(sb.x[:sb.n[0]], sb.w[:sb.n[0]], strict=True)}


def _branching_model():
    """State 0 under action 0 moves to 1 or 2 (reward -1, in that order in the model) or bumps
    (reward -5, back to 0); 1 and 2 stay or bump."""
    return source_model(3, 1, [0, 0, 0, 1, 2, 2], [0] * 6, [1, 2, 0, 1, 2, 2],
                  [-1.0, -1.0, -5.0, -1.0, -1.0, -5.0], [1, 1, 2, 1, 1, 1])


def _believe(sb, weights):
    """Set the tracked list to ``weights`` (state: mass, in that order), no floor change."""
    sb.mark[:] = -1
    for j, (x, w) in enumerate(weights.items()):
        sb.x[j], sb.w[j], sb.mark[x] = x, w, j
    sb.n[0] = len(weights)


# -- a two-state chain, by hand ---------------------------------------------------------------

def test_two_state_chain_by_hand():
    """States 0 -> 1 -> 0 (reward -1), uniform prior, eps 0.1, c0 2, pruning share 0.05.

    Episode 1 starts in id 0, nothing counted: all floor, expanded onto the prior, w = (0.5,
    0.5). The step to id 1: each state moves to the other, so the prediction lists 1 then 0,
    each (1 - eps) 0.5 = 0.45, and the floor gets eps = 0.1; id 1 has no counts, so the
    emission changes nothing. Its counts: 0.45 and 0.45, floor 0.1. The advice: 0.45 * 20 +
    0.45 * 10 + 0.1 * 15 = 15.

    Episode 2 starts in id 1: the floor's posterior mass is 1 + tot / c0 = 1.5, of which the
    counts 0.45 / c0 = 0.225 each reach the pruning share (0.05 * 1.5) and are promoted;
    normalised, 0.15 each and a floor of 0.7 > 0.5, so the floor is expanded: w = (0.5, 0.5),
    the dense posterior prior * E with E = 1 + (0.45 + 0.1 * 0.5) / (2 * 0.5) = 1.5 for both.
    """
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [-1.0, -1.0])
    loc = ident.localisation(model, np.array([[10.0], [20.0]]), eps=0.1, c0=2.0, sparse=True,
                             prune=0.1, expand=0.5)
    ib, state, sb, sm = _filter(loc, 2)
    assert ib.sp_prune == pytest.approx(0.05)  # 0.1 times the uniform share 1 / 2
    assert list(ib.floor_like) == [1.0]
    sparse_start(0, sb, sm)
    assert _listed(sb) == {0: 0.5, 1: 0.5} and sb.lam[0] == 0.0
    np.testing.assert_array_equal(state.belief[0], [0.5, 0.5])
    sparse_step(0, -1.0, 1, 1, sb, sm)
    assert list(sb.x[:2]) == [1, 0]
    assert _listed(sb) == pytest.approx({1: 0.45, 0: 0.45}) and sb.lam[0] == pytest.approx(0.1)
    np.testing.assert_allclose(state.belief[1], [0.45, 0.45])
    assert state.belief_floor[1] == pytest.approx(0.1) and state.belief_tot[1] == 1.0
    out = np.zeros(1)
    sparse_values(sb, ib, out)
    assert out[0] == pytest.approx(15.0)
    sparse_start(1, sb, sm)
    assert _listed(sb) == pytest.approx({0: 0.5, 1: 0.5}) and sb.lam[0] == 0.0

    ref = SparseFilter(loc, loc.start_state(2, 1), Counter())  # the reference, alike
    ref.start(0)
    ref.step(0, -1.0, 1)
    assert list(ref.w) == [1, 0] and ref.w == pytest.approx({1: 0.45, 0: 0.45})
    assert ref.values() == pytest.approx([15.0])
    ref.start(1)
    assert ref.events["promoted"] == 1 and ref.events["expanded"] == 2


# -- random small models --------------------------------------------------------------------



def _random_counts(rng, state, X, n_ids):
    state.belief[:] = rng.random((n_ids, X)) * rng.integers(0, 2, (n_ids, X)) * 5
    state.belief_floor[:] = rng.random(n_ids) * 3
    state.belief_tot[:] = state.belief_floor + state.belief.sum(axis=1)
    state.smax[:] = state.belief.max(axis=1)


@settings(max_examples=60, deadline=None)
@given(models(), st.integers(0, 2**32 - 1), st.floats(0.3, 30.0))
def test_the_emission_is_exact_without_pruning(model, seed, c0):
    """With no pruning, the emission's closed form is the dense filter's: the belief written
    out after the emission of id s is ``b * E(., s)`` normalised, ``E = 1 + counts / (c0
    prior)`` with the soft counts written out, ``belief(s) + floor(s) prior``; and those
    counts grow by the belief."""
    rng = np.random.default_rng(seed)
    X, m = model.n_states, model.n_actions
    src_q = rng.normal(size=(X, m))
    loc = ident.localisation(model, src_q, eps=0.05, c0=c0, sparse=True, prune=0.0,
                             expand=0.999)
    n_ids = 3
    ib, state, sb, sm = _filter(loc, n_ids)
    _random_counts(rng, state, X, n_ids)
    s = int(rng.integers(n_ids))
    counts = state.belief[s] + state.belief_floor[s] * ib.prior
    sparse_start(s, sb, sm)  # from the prior: the dense posterior prior * E
    prior = ib.prior
    E = np.where((prior > 0) & (counts > 0), 1 + counts / (c0 * np.where(prior > 0, prior, 1)), 1)
    want = prior * E / (prior * E).sum()
    np.testing.assert_allclose(_dense(sb, ib), want, rtol=1e-9, atol=1e-12)
    after = state.belief[s] + state.belief_floor[s] * ib.prior
    np.testing.assert_allclose(after, counts + want, rtol=1e-9, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(models(), st.integers(0, 2**32 - 1), st.floats(0.0, 0.45))
def test_invariants_along_random_steps(model, seed, prune):
    """After every step: mass one, no listed state below the pruning share, each listed once
    and marked at its place, nothing else marked; the kernel equals the reference bit for bit."""
    rng = np.random.default_rng(seed)
    X, m = model.n_states, model.n_actions
    loc = ident.localisation(model, rng.normal(size=(X, m)), eps=0.1, c0=5.0, sparse=True,
                             prune=prune, expand=0.5)
    n_ids = 4
    ib, state, sb, sm = _filter(loc, n_ids)
    ref = SparseFilter(loc, loc.start_state(n_ids, m), Counter())
    s = int(rng.integers(n_ids))
    sparse_start(s, sb, sm)
    ref.start(s)
    for _ in range(25):
        if rng.random() < 0.15:
            s = int(rng.integers(n_ids))
            sparse_start(s, sb, sm)
            ref.start(s)
        else:
            a, r, s = int(rng.integers(m)), float(rng.choice([-1.0, -5.0, 7.0])), \
                int(rng.integers(n_ids))
            sparse_step(a, r, s, m, sb, sm)
            ref.step(a, r, s)
        n = sb.n[0]
        assert sb.w[:n].sum() + sb.lam[0] == pytest.approx(1.0, abs=1e-9)
        assert np.all(sb.w[:n] >= ib.sp_prune) and sb.lam[0] >= 0.0
        assert len(set(sb.x[:n])) == n
        assert np.all(sb.mark[sb.x[:n]] == np.arange(n))
        assert np.count_nonzero(sb.mark >= 0) == n and np.all(sb.nmark == -1)
        assert list(sb.x[:n]) == list(ref.w) and list(sb.w[:n]) == list(ref.w.values())
        assert sb.lam[0] == ref.lam
    for got, want in zip(state, ref.state, strict=True):
        np.testing.assert_array_equal(got, want)


@settings(max_examples=40, deadline=None)
@given(models(), st.integers(0, 2**32 - 1))
def test_the_readers_read_the_belief_written_out(model, seed):
    """The advice (posterior mean of the source's values), the gate's confidence and the
    posterior draw, each in closed form over the list and the floor, against the belief
    written out densely."""
    rng = np.random.default_rng(seed)
    X, m = model.n_states, model.n_actions
    src_q = rng.normal(size=(X, m))
    loc = ident.localisation(model, src_q, eps=0.2, c0=3.0, sparse=True, prune=0.05)
    ib, state, sb, sm = _filter(loc, 2)
    sparse_start(0, sb, sm)
    sparse_step(0, -1.0, 1, m, sb, sm)
    b = _dense(sb, ib)
    out = np.zeros(m)
    sparse_values(sb, ib, out)
    np.testing.assert_allclose(out, b @ src_q, rtol=1e-9, atol=1e-12)
    greedy = np.argmax(src_q, axis=1)
    conf = sparse_confidence(sb, ib, greedy, np.zeros(m))
    assert conf == pytest.approx(np.bincount(greedy, weights=b, minlength=m).max())
    n_u = 4000  # the draw by evenly spaced u: each state's share of them is its mass
    keys = [tuple(q) for q in src_q]  # a state is known by its values (ties pooled)
    drawn = Counter()
    for u in (np.arange(n_u) + 0.5) / n_u:
        sparse_sample(sb, ib, out, u)
        drawn[tuple(out)] += 1.0 / n_u
    for key in set(keys):
        mass = sum(b[i] for i, k in enumerate(keys) if k == key)
        assert drawn[key] == pytest.approx(mass, abs=2.0 * X / n_u)


def test_a_pinned_state_is_tracked_alone():
    """The filter's point: once an id's counts pin its source state, the belief holds that
    state alone, whatever the number of source states (a 50-state cycle; 200 visits are
    pinning evidence for c0 = 10, not for the default c0 = 1000, where the belief stays
    broad as the dense filter's does)."""
    X = 50
    model = source_model(X, 1, list(range(X)), [0] * X, [(x + 1) % X for x in range(X)], [-1.0] * X)
    loc = ident.localisation(model, np.arange(X, dtype=float)[:, None], c0=10.0, sparse=True)
    ib, state, sb, sm = _filter(loc, X)
    for x in range(X):  # id x has been seen 200 times in state x
        state.belief[x, x] = 200.0
        state.belief_tot[x] = 200.0
        state.smax[x] = 200.0
    sparse_start(3, sb, sm)
    assert sb.n[0] == 1 and sb.x[0] == 3
    for t in range(4, 30):
        sparse_step(0, -1.0, t % X, 1, sb, sm)
        assert sb.n[0] == 1 and sb.x[0] == t % X and sb.w[0] > 0.95


def test_a_committed_hypothesis_follows_its_most_believed_successor():
    """State 0 under action 0 moves to 1 or 2 (reward -1, 1/2 each), or bumps (reward -5, back
    to 0). The hypothesis 0 after (0, -1) goes to the successor the belief holds most; to the
    one successor still tracked; nowhere (-1) once neither is tracked, after a reward the
    model never gives, or from no hypothesis."""
    model = _branching_model()
    loc = ident.localisation(model, np.eye(3)[:, :1], sparse=True, commit=True)
    ib, state, sb, sm = _filter(loc, 3)

    _believe(sb, {2: 0.3, 1: 0.7})
    assert sparse_follow(0, 0, -1.0, 1, sb, sm) == 1
    _believe(sb, {2: 0.6, 1: 0.4})
    assert sparse_follow(0, 0, -1.0, 1, sb, sm) == 2
    _believe(sb, {2: 1.0})
    assert sparse_follow(0, 0, -1.0, 1, sb, sm) == 2
    assert sparse_follow(0, 0, -5.0, 1, sb, sm) == -1  # the bump's successor 0 is not tracked
    _believe(sb, {0: 1.0})
    assert sparse_follow(0, 0, -5.0, 1, sb, sm) == 0
    _believe(sb, {1: 0.7, 2: 0.3})
    assert sparse_follow(0, 0, 3.0, 1, sb, sm) == -1  # a reward the model never gives
    _believe(sb, {0: 0.4, 1: 0.3, 2: 0.3})
    assert sparse_follow(-1, 0, -1.0, 1, sb, sm) == -1  # no hypothesis: nothing to follow
    assert sparse_follow(-1, 0, -5.0, 1, sb, sm) == -1
    out = np.zeros(1)
    _believe(sb, {2: 0.25, 0: 0.5})
    sb.lam[0] = 0.25  # the floor: the prior's cumulative weights 1/3, 2/3, 1
    for u, want in ((0.1, 2), (0.3, 0), (0.76, 0), (0.85, 1), (0.95, 2)):
        assert sparse_pick(sb, ib, u) == want
        sparse_sample(sb, ib, out, u)
        assert out[0] == ib.src_q[want, 0]


def test_the_resting_filter_carries_and_resumes_by_hand():
    """While the filter rests, the hypothesis follows the model alone. State 0 under action 0
    moves to 1 (1 try) or 2 (3 tries), both with reward -1, or bumps (reward -5, 2 tries):
    carried with -1 it goes to 2, the most probable of its class even though 1 comes first
    in the model; with -5 to 0; with a reward of no class, or from -1, nowhere (-1). From 1,
    whose outcomes are 1 and 2 once each, the first of the equal ones: 1.

    Resuming at id 0 (no counts yet) from the carried 2: ``1 - eps = 0.8`` on it and the
    floor ``eps = 0.2``, unchanged by an emission without counts; its soft counts 0.8, floor
    0.2, one visit. Resuming from -1 is the prior, expanded onto its three states."""
    model = source_model(3, 1, [0, 0, 0, 1, 1, 2], [0] * 6, [1, 2, 0, 1, 2, 2],
                   [-1.0, -1.0, -5.0, -1.0, -1.0, -1.0], [1, 3, 2, 1, 1, 1])
    loc = ident.localisation(model, np.array([[1.0], [2.0], [3.0]]), eps=0.2, c0=2.0,
                             sparse=True, commit=True, lazy=True)
    ib, state, sb, sm = _filter(loc, 2)
    assert [sparse_carry(0, 0, r, 1, sm) for r in (-1.0, -5.0, 7.0)] == [2, 0, -1]
    assert sparse_carry(-1, 0, -1.0, 1, sm) == -1
    assert sparse_carry(1, 0, -1.0, 1, sm) == 1
    sparse_resume(2, 0, sb, sm)
    assert _listed(sb) == pytest.approx({2: 0.8}) and sb.lam[0] == pytest.approx(0.2)
    np.testing.assert_allclose(state.belief[0], [0.0, 0.0, 0.8])
    assert state.belief_floor[0] == pytest.approx(0.2) and state.belief_tot[0] == 1.0
    sparse_resume(-1, 1, sb, sm)
    assert _listed(sb) == pytest.approx({0: 1 / 3, 1: 1 / 3, 2: 1 / 3}) and sb.lam[0] == 0.0
    # from -1 at id 0, which has counts (0.8 on state 2): the floor (mass 1, posterior 1 + 1 /
    # c0 = 1.5) promotes state 2 (lam 0.8 / c0 = 0.4), normalised 0.4 / 1.5, and the rest of
    # the floor (1.1 / 1.5) is expanded onto the three states: 2 first, then 0 and 1
    sparse_resume(-1, 0, sb, sm)
    assert list(sb.x[:3]) == [2, 0, 1]
    assert _listed(sb) == pytest.approx({2: 0.4 / 1.5 + 1.1 / 4.5, 0: 1.1 / 4.5, 1: 1.1 / 4.5})

    ref = SparseFilter(loc, loc.start_state(2, 1), Counter())  # the reference, alike
    assert [ref.carry(0, 0, r) for r in (-1.0, -5.0, 7.0)] == [2, 0, -1]
    assert ref.carry(1, 0, -1.0) == 1
    ref.resume(2, 0)
    assert ref.w == pytest.approx({2: 0.8}) and ref.lam == pytest.approx(0.2)
    ref.resume(-1, 1)
    assert ref.w == pytest.approx({0: 1 / 3, 1: 1 / 3, 2: 1 / 3}) and ref.events["resumed"] == 2


def test_the_draw_at_the_edges():
    """Rounding that leaves ``u`` beyond the tracked mass with no floor gives the last
    tracked state; a draw from the floor beyond the prior's last weight gives the last state
    the prior covers (a state the model leads into but the source never tried has prior 0
    and is never drawn)."""
    model = source_model(3, 1, [0, 1], [0, 0], [2, 0], [-1.0, -1.0])  # state 2 never tried
    loc = ident.localisation(model, np.array([[1.0], [2.0], [3.0]]), sparse=True)
    ib, state, sb, sm = _filter(loc, 2)
    assert list(ib.prior) == [0.5, 0.5, 0.0]
    sb.x[:2], sb.w[:2], sb.mark[[1, 0]], sb.n[0], sb.lam[0] = [1, 0], [0.45, 0.45], [0, 1], 2, 0.0
    assert sparse_pick(sb, ib, 0.95) == 0  # the tracked mass sums to 0.9 < u, no floor
    sb.n[0], sb.mark[[0, 1]], sb.lam[0] = 0, -1, 1.0
    assert sparse_pick(sb, ib, 0.999999999) == 1
    assert sparse_pick(sb, ib, 1.5) == 1  # beyond the cumulative weights: not state 2


def test_a_state_outside_the_prior_gets_no_evidence_and_no_promotion():
    """State 2 is reached (0 -> 2) but never tried: prior 0, where E is undefined. Its
    counts give it no evidence (E = 1) and are never promoted from the floor; the prior's
    states' are."""
    model = source_model(3, 1, [0, 1], [0, 0], [2, 0], [-1.0, -1.0])
    loc = ident.localisation(model, np.zeros((3, 1)), eps=0.1, c0=1.0, sparse=True, prune=0.0,
                             expand=0.99)
    ib, state, sb, sm = _filter(loc, 2)
    state.belief[1] = [0.0, 3.0, 5.0]  # id 1: counts on 1 and on the untried 2
    state.belief_tot[1], state.smax[1] = 8.0, 5.0
    sparse_start(0, sb, sm)  # id 0, nothing counted: the prior (0.5, 0.5), expanded
    # 0 -> 2 and 1 -> 0 (reward -1): w = (1 - eps) 0.5 = 0.45 on 2 and on 0, floor eps = 0.1.
    # Emission of id 1 (floor count 0): 2 is outside the prior (E = 1) and 0 has no count
    # (E = 1); the floor's mass 0.1 (1 + 8 / c0) = 0.9 holds 0.1 * 3 / c0 = 0.3 on state 1,
    # promoted, and nothing on 2; total 1.8.
    sparse_step(0, -1.0, 1, 1, sb, sm)
    assert _listed(sb) == pytest.approx({2: 0.25, 0: 0.25, 1: 0.3 / 1.8})
    assert list(sb.x[:3]) == [2, 0, 1] and sb.lam[0] == pytest.approx(0.6 / 1.8)


def test_an_overflowing_emission_falls_back_to_the_prior():
    """Counts that overflow the evidence (c0 tiny): the belief is the prior, all floor, mass
    one (then expanded onto the prior's support)."""
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [-1.0, -1.0])
    loc = ident.localisation(model, np.zeros((2, 1)), c0=1e-320, sparse=True)
    ib, state, sb, sm = _filter(loc, 2)
    state.belief[1] = [1e300, 1e300]
    state.belief_tot[1], state.smax[1] = 2e300, 1e300
    sparse_start(0, sb, sm)
    sparse_step(0, -1.0, 1, 1, sb, sm)
    assert _listed(sb) == {0: 0.5, 1: 0.5} and sb.lam[0] == 0.0
    ref = SparseFilter(loc, loc.start_state(2, 1), Counter())
    ref.state.belief[1] = [1e300, 1e300]
    ref.state.belief_tot[1], ref.state.smax[1] = 2e300, 1e300
    ref.start(0)
    ref.step(0, -1.0, 1)
    assert ref.events["emission-fallback"] == 1 and ref.w == {0: 0.5, 1: 0.5}


def test_bad_options_are_refused():
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [-1.0, -1.0])
    q = np.zeros((2, 1))
    with pytest.raises(InputError, match="kappa = 1"):
        ident.localisation(model, q, kappa=0.5, sparse=True)
    # prune is a multiple of the uniform share (1 / 2 here): 0.6 prunes below 0.3 < expand
    assert ident.localisation(model, q, sparse=True, prune=0.6, expand=0.5).sp_prune == 0.6
    with pytest.raises(InputError, match=r"pruning share \(prune = 1.2 times 1 / 2"):
        ident.localisation(model, q, sparse=True, prune=1.2, expand=0.5)
    with pytest.raises(InputError, match="prune >= 0"):
        ident.localisation(model, q, sparse=True, prune=-0.1)
    with pytest.raises(InputError, match="eps < expand"):
        ident.localisation(model, q, sparse=True, eps=0.6, expand=0.5)
    with pytest.raises(InputError, match="expand < 1"):
        ident.localisation(model, q, sparse=True, expand=1.5)
    # distinct rewards must lie more than twice the tolerance (1e-9) apart
    near = source_model(2, 1, [0, 1], [0, 0], [1, 0], [0.0, 2.5e-9])
    assert ident.localisation(near, q, sparse=True).sparse
    with pytest.raises(InputError, match=r"more than 2e-09 apart"):
        ident.localisation(source_model(2, 1, [0, 1], [0, 0], [1, 0], [0.0, 2e-9]), q, sparse=True)
    with pytest.raises(InputError, match="sparse filter"):
        ident.localisation(model, q, commit=True)
    with pytest.raises(InputError, match="resting filter"):
        ident.localisation(model, q, sparse=True, lazy=True)
    with pytest.raises(InputError, match="exclude each other"):
        ident.localisation(model, q, sparse=True, commit=True, sample=True)
    with pytest.raises(InputError, match=r"commit_mode=True\) needs committed hypotheses"):
        ident.localisation(model, q, sparse=True, commit_mode=True)
    many = source_model(1, 1, [0] * 70, [0] * 70, [0] * 70, [float(k) for k in range(70)])
    with pytest.raises(InputError, match="distinct rewards"):
        ident.localisation(many, np.zeros((1, 1)), sparse=True)


def test_the_start_state_prior_by_hand():
    """Three states, the source's episodes started 3 times in state 2 and once in state 0
    (never in 1): start prior (0.25, 0, 0.75). With eps 0.1 an episode's belief starts with
    0.9 of it tracked, state 0 then 2 (0.225, 0.675), and eps = 0.1 in the floor; the first id
    has no counts, so the emission changes nothing and nothing is pruned (share 0.1 / 3)."""
    model = ident.SourceModel.from_log(np.array([0, 1, 2]), np.zeros(3, int), np.array([1, 2, 0]),
                                       -np.ones(3), np.ones(3), 3, 1)
    model = replace(model, starts=np.array([1.0, 0.0, 3.0]))
    loc = ident.localisation(model, np.array([[1.0], [2.0], [4.0]]), eps=0.1, c0=2.0,
                             sparse=True, commit=True, start=True)
    ib, state, sb, sm = _filter(loc, 2)
    assert list(ib.start_sup) == [0, 2] and list(ib.start_p) == [0.25, 0.75]
    sparse_start(1, sb, sm)
    assert list(sb.x[:sb.n[0]]) == [0, 2]
    assert _listed(sb) == pytest.approx({0: 0.225, 2: 0.675}) and sb.lam[0] == pytest.approx(0.1)
    np.testing.assert_allclose(state.belief[1], [0.225, 0.0, 0.675])
    ref = SparseFilter(loc, loc.start_state(2, 1), Counter())
    ref.start(1)
    assert ref.w == _listed(sb) and ref.lam == sb.lam[0] and ref.events["start-prior"] == 1
    # without it, the same episode starts all floor, spread over the prior (the three states)
    plain = ident.localisation(model, np.zeros((3, 1)), eps=0.1, c0=2.0, sparse=True)
    ib2, _, sb2, sm2 = _filter(plain, 2)
    assert ib2.start_sup.size == 0
    sparse_start(1, sb2, sm2)
    assert _listed(sb2) == pytest.approx({0: 1 / 3, 1: 1 / 3, 2: 1 / 3})


def test_the_start_state_prior_needs_the_sources_start_counts():
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [-1.0, -1.0])
    q = np.zeros((2, 1))
    with pytest.raises(InputError, match="start counts"):
        ident.localisation(model, q, sparse=True, start=True)
    with pytest.raises(InputError, match="needs the sparse filter"):
        ident.localisation(model, q, start=True)
    world_counts = np.ones(1)
    with pytest.raises(InputError, match="one non-negative count per source id"):
        ident.SourceModel.from_outcome_counts(_one_state_world(), np.array([0]), world_counts,
                                              starts=np.array([1.0, 2.0]))


def _one_state_world():
    from fconcepts.worlds import FiniteWorld

    return FiniteWorld.from_deterministic(np.zeros((1, 1), int), -np.ones((1, 1)),
                                          np.ones((1, 1), bool), np.ones(1))


def test_the_source_counts_its_start_states():
    """``record_outcomes`` also counts the ids episodes start in: one per episode, only where
    the world starts (the taxi: the 300 states with the passenger waiting elsewhere than the
    destination), seen through the agent's sensor; the protocol's source model keeps them."""
    from fconcepts.learning import learn
    from fconcepts.worlds.taxi import taxi_world

    world = taxi_world()
    percept = np.arange(world.n_states)[::-1].copy()  # ids not the world's states
    res = learn(world, 400, percept=percept, seed=3, record_outcomes=True)
    assert res.start_counts.sum() == 400 and res.start_counts.shape == (world.n_states,)
    started = np.flatnonzero(res.start_counts)
    assert set(started) <= set(percept[np.flatnonzero(world.start > 0)])
    assert started.size > 200  # 400 draws from 300 equally likely starts
    assert learn(world, 3, percept=percept, seed=3).start_counts is None


# -- the edges the mutation check found untested (docs/mutation.md, round 3) -----------------

def test_the_floor_promotes_its_counted_share_when_c0_is_below_one():
    """The two-state chain with c0 = 0.5 and id 1 counted once in state 1. After the step to
    id 1 the prediction is 0.45 on each state and the floor 0.1; the emission multiplies state
    1 by E = 1 + 1 / (0.5 * 0.5) = 5 (2.25), leaves state 0 (0.45), and the floor's mass is
    0.1 (1 + 1 / 0.5) = 0.3, total 3. Its part on state 1, 0.1 * 1 / 0.5 = 0.2, reaches the
    share (0.2 >= 0.05 * 3) and is promoted: w = (2.45 / 3 on 1, 0.15 on 0), floor 0.1 / 3,
    which written out is the dense posterior (1/6, 5/6)."""
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [-1.0, -1.0])
    loc = ident.localisation(model, np.zeros((2, 1)), eps=0.1, c0=0.5, sparse=True)
    ib, state, sb, sm = _filter(loc, 2)
    state.belief[1] = [0.0, 1.0]
    state.belief_tot[1], state.smax[1] = 1.0, 1.0
    sparse_start(0, sb, sm)
    sparse_step(0, -1.0, 1, 1, sb, sm)
    assert _listed(sb) == pytest.approx({1: 2.45 / 3, 0: 0.15})
    assert sb.lam[0] == pytest.approx(0.1 / 3)
    np.testing.assert_allclose(_dense(sb, ib), [1 / 6, 5 / 6])


def test_an_id_without_counts_gives_no_evidence_even_when_c0_prior_underflows():
    """An id with no counts (no floor count either) leaves the prediction as it is: E = 1 is
    not computed, so a c0 so small that c0 * prior is 0 (the smallest double, 5e-324, times
    1/2) does not turn it into 0 / 0."""
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [-1.0, -1.0])
    loc = ident.localisation(model, np.zeros((2, 1)), eps=0.1, c0=5e-324, sparse=True)
    ib, state, sb, sm = _filter(loc, 2)
    assert 5e-324 * ib.prior[0] == 0.0
    sparse_start(0, sb, sm)
    sparse_step(0, -1.0, 1, 1, sb, sm)
    assert _listed(sb) == pytest.approx({1: 0.45, 0: 0.45}) and sb.lam[0] == pytest.approx(0.1)


def test_a_reward_at_the_tolerance_matches_its_class():
    """A reward exactly REWARD_TOL (1e-9) from the model's 0 is that reward: the prediction
    follows the model (0.45 each, floor 0.1) and the hypothesis its successor, instead of
    the prior's fall-back and no successor."""
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [0.0, 0.0])
    loc = ident.localisation(model, np.zeros((2, 1)), eps=0.1, c0=2.0, sparse=True,
                             commit=True)
    ib, state, sb, sm = _filter(loc, 2)
    sparse_start(0, sb, sm)
    sparse_step(0, 1e-9, 1, 1, sb, sm)
    assert list(sb.x[:2]) == [1, 0]
    assert _listed(sb) == pytest.approx({1: 0.45, 0: 0.45}) and sb.lam[0] == pytest.approx(0.1)
    assert sparse_follow(0, 0, -1e-9, 1, sb, sm) == 1
    assert sparse_follow(0, 0, 2e-9, 1, sb, sm) == -1


def test_the_draw_takes_half_open_intervals():
    """A tracked state j is drawn for u in [acc_(j-1), acc_j) and the floor's state x for t in
    [cdf(x-1), cdf(x)): a u on a boundary draws the next state, and u = 0 never a state the
    prior gives no mass (state 0, reached but never tried: prior (0, 1/2, 1/2))."""
    model = source_model(3, 1, [1, 2], [0, 0], [2, 0], [-1.0, -1.0])
    loc = ident.localisation(model, np.zeros((3, 1)), sparse=True)
    ib, state, sb, sm = _filter(loc, 2)
    assert list(ib.prior_cdf) == [0.0, 0.5, 1.0]
    sb.n[0], sb.lam[0] = 0, 1.0  # all floor
    assert sparse_pick(sb, ib, 0.0) == 1
    assert sparse_pick(sb, ib, 0.5) == 2
    sb.x[:2], sb.w[:2], sb.mark[[2, 1]], sb.n[0], sb.lam[0] = [2, 1], [0.25, 0.5], [0, 1], 2, 0.25
    assert sparse_pick(sb, ib, 0.25) == 1  # on the first state's cumulative weight
    assert sparse_pick(sb, ib, 0.75) == 1  # on the tracked total: the floor's t = 0


def test_the_draw_with_no_floor_or_nothing_tracked():
    """No floor and u beyond the one tracked state's mass (rounding): that state, not a draw
    from the prior; an empty belief (nothing tracked, no floor): the prior's draw by u itself;
    from the floor beyond the prior's last weight with only state 0 in the prior: state 0."""
    model = source_model(3, 1, [0, 1], [0, 0], [2, 0], [-1.0, -1.0])  # prior (1/2, 1/2, 0)
    loc = ident.localisation(model, np.zeros((3, 1)), sparse=True)
    ib, state, sb, sm = _filter(loc, 2)
    sb.x[0], sb.w[0], sb.mark[0], sb.n[0], sb.lam[0] = 0, 0.9, 0, 1, 0.0
    assert sparse_pick(sb, ib, 0.95) == 0
    sb.n[0], sb.mark[0] = 0, -1
    assert sparse_pick(sb, ib, 0.25) == 0 and sparse_pick(sb, ib, 0.75) == 1
    one = source_model(2, 1, [0], [0], [1], [-1.0])  # state 1 reached, never tried: prior (1, 0)
    ib1, _, sb1, _ = _filter(ident.localisation(one, np.zeros((2, 1)), sparse=True), 1)
    sb1.lam[0] = 1.0
    assert sparse_pick(sb1, ib1, 1.0) == 0


def test_a_committed_hypothesis_takes_the_first_of_equal_successors_and_never_a_massless_one():
    """State 0 under (0, -1) moves to 1 or 2, in that order in the model: with equal belief
    the first (1); a tracked successor without mass (a pruning share of 0 keeps it) is ruled
    out like an untracked one."""
    model = _branching_model()
    loc = ident.localisation(model, np.eye(3)[:, :1], sparse=True, commit=True, prune=0.0)
    ib, state, sb, sm = _filter(loc, 3)

    _believe(sb, {2: 0.5, 1: 0.5})
    assert sparse_follow(0, 0, -1.0, 1, sb, sm) == 1
    _believe(sb, {0: 1.0, 1: 0.0})
    assert sparse_follow(0, 0, -1.0, 1, sb, sm) == -1
    ref = SparseFilter(loc, loc.start_state(3, 1), Counter())
    ref.w = {2: 0.5, 1: 0.5}
    assert ref.follow(0, 0, -1.0) == 1
    ref.w = {0: 1.0, 1: 0.0}
    assert ref.follow(0, 0, -1.0) == -1


def test_the_option_checks_hold_at_their_boundaries():
    """Each check of the sparse filter's options refuses its boundary and accepts just inside
    it (the mutation check's survivors: a `<` read as `<=` passes every value but the
    boundary)."""
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [-1.0, -1.0])
    q = np.zeros((2, 1))
    with pytest.raises(InputError, match="kappa = 1"):
        ident.localisation(model, q, kappa=1.5, sparse=True)
    with pytest.raises(InputError, match="eps < expand"):
        ident.localisation(model, q, sparse=True, eps=0.5, expand=0.5)
    with pytest.raises(InputError, match="expand < 1"):
        ident.localisation(model, q, sparse=True, expand=1.0)
    # a pruning share equal to expand (1.0 times 1 / 2 = 0.5) is refused
    with pytest.raises(InputError, match="must lie below expand"):
        ident.localisation(model, q, sparse=True, prune=1.0, expand=0.5)
    # rewards 1e-9 apart (below twice the tolerance) are refused, 64 distinct ones accepted
    with pytest.raises(InputError, match=r"more than 2e-09 apart"):
        ident.localisation(source_model(2, 1, [0, 1], [0, 0], [1, 0], [0.0, 1e-9]), q, sparse=True)
    most = source_model(1, 1, [0] * 64, [0] * 64, [0] * 64, [float(k) for k in range(64)])
    assert ident.localisation(most, np.zeros((1, 1)), sparse=True).sparse
    # only the rewards of non-final outcomes are classes: a final one 1e-9 from one is accepted
    ends = source_model(2, 1, [0, 1], [0, 0], [1, -1], [0.0, 1e-9])
    assert ident.localisation(ends, q, sparse=True).sparse
    # the start-state prior needs start counts that sum to more than 0; one start is enough
    with pytest.raises(InputError, match="needs the source.s start counts"):
        ident.localisation(replace(model, starts=np.zeros(2)), q, sparse=True, commit=True,
                           start=True)
    one = ident.localisation(replace(model, starts=np.array([0.0, 1.0])), q, sparse=True,
                             commit=True, start=True)
    assert one.start_prior.tolist() == [0.0, 1.0]
    # the uniform share of a prior on one state is 1, and of an empty prior taken as 1
    assert ident.Identification(prior=np.array([0.0, 1.0, 0.0]), sp_prune=0.3
                                ).pruning_share() == 0.3
    assert ident.Identification(prior=np.zeros(3), sp_prune=0.3).pruning_share() == 0.3


def test_the_start_counts_are_checked():
    """``SourceModel.from_outcome_counts`` takes one non-negative start count per source id."""
    from fconcepts.worlds.taxi import taxi_world

    world = taxi_world()
    ids = np.arange(world.n_states)
    counts = world.prob * 10.0
    ok = ident.SourceModel.from_outcome_counts(world, ids, counts, starts=np.ones(world.n_states))
    assert ok.starts.sum() == world.n_states
    for bad in (np.ones(world.n_states - 1), np.r_[-1.0, np.ones(world.n_states - 1)]):
        with pytest.raises(InputError, match="one non-negative count per source id"):
            ident.SourceModel.from_outcome_counts(world, ids, counts, starts=bad)


def test_carry_resume_and_start_by_hand_with_two_actions_and_one_start():
    """Two actions, and outcomes listed most probable first. From state 0 action 0 leads to 1;
    action 1 to 0 (3 tries) or 2 (1 try): carried with action 1 the hypothesis goes to 0, the
    more probable, though a later outcome differs from it. Resuming on hypothesis 0 (a valid
    state, not "none") puts ``1 - eps`` on it. With one start state (state 1 counted as the
    source's only start) an episode's belief is ``1 - eps`` on it and ``eps`` in the floor."""
    model = source_model(3, 2, [0, 0, 0, 1, 2], [0, 1, 1, 0, 1], [1, 0, 2, 2, 0],
                   [-1.0, -1.0, -1.0, -1.0, -1.0], [1, 3, 1, 1, 1])
    model = replace(model, starts=np.array([0.0, 4.0, 0.0]))
    loc = ident.localisation(model, np.zeros((3, 2)), eps=0.2, c0=2.0, sparse=True,
                             commit=True, lazy=True, start=True)
    ib, state, sb, sm = _filter(loc, 2)
    assert sparse_carry(0, 0, -1.0, 2, sm) == 1
    assert sparse_carry(0, 1, -1.0, 2, sm) == 0
    assert sparse_carry(2, 1, -1.0, 2, sm) == 0
    sparse_resume(0, 0, sb, sm)
    assert _listed(sb) == pytest.approx({0: 0.8}) and sb.lam[0] == pytest.approx(0.2)
    sparse_start(1, sb, sm)
    assert _listed(sb) == pytest.approx({1: 0.8}) and sb.lam[0] == pytest.approx(0.2)
    ref = SparseFilter(loc, loc.start_state(2, 2), Counter())  # the reference, alike
    assert [ref.carry(0, a, -1.0) for a in (0, 1)] == [1, 0]


def test_the_posteriors_mode_as_the_hypothesis_by_hand():
    """With ``mode`` the hypothesis is the most believed tracked state, the first of equal
    ones in list order, whatever the uniform; with nothing tracked it is the floor's draw by
    the uniform; without ``mode`` it is the draw (:func:`sparse_pick`). The reference agrees."""
    model = _branching_model()
    loc = ident.localisation(model, np.eye(3)[:, :1], sparse=True, commit=True, commit_mode=True)
    ib, state, sb, sm = _filter(loc, 3)
    assert ib.commit_mode
    weights = {2: 0.2, 1: 0.35, 0: 0.35}  # states 1 and 0 equal: 1 comes first
    _believe(sb, weights)
    sb.lam[0] = 0.1
    ref = SparseFilter(loc, loc.start_state(3, 1), Counter())
    ref.w, ref.lam = dict(weights), 0.1
    for u in (0.0, 0.1, 0.5, 0.99):
        assert sparse_hypothesis(sb, ib, u) == 1 == ref.hypothesis(u, True)
    sb.w[0] = 0.5  # state 2, first in the list, now the most believed
    ref.w[2] = 0.5
    assert sparse_hypothesis(sb, ib, 0.9) == 2 == ref.hypothesis(0.9, True)
    drawn = ident.localisation(model, np.eye(3)[:, :1], sparse=True, commit=True)
    ibd = drawn.kernel_bundle(1)
    assert not ibd.commit_mode
    for u in (0.1, 0.3, 0.6, 0.95):  # the draw: state 2 below 0.5, 1 below 0.85, then 0
        assert sparse_hypothesis(sb, ibd, u) == sparse_pick(sb, ibd, u) == ref.hypothesis(u, False)
    assert [sparse_pick(sb, ibd, u) for u in (0.1, 0.6, 0.95)] == [2, 1, 0]
    sb.mark[:], sb.n[0], sb.lam[0] = -1, 0, 1.0  # nothing tracked: the floor's draw
    ref.w, ref.lam = {}, 1.0
    for u in (0.1, 0.9):
        assert sparse_hypothesis(sb, ib, u) == sparse_pick(sb, ib, u) == ref.hypothesis(u, True)
