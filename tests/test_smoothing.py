"""Smoothing of the sparse filter's soft counts (issue 14, :mod:`fconcepts._kernels.smoothing`):
a hand-worked episode (with its end, cut, and an end the model never saw), the invariants of
the backward pass on random models against the plain-Python reference bit for bit, and its
input error. The whole learning loop with it is checked bit for bit against the reference in
``tests/test_reference_identification.py`` (``localisation-commit-smooth``)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts import identification as ident
from fconcepts._kernels import bundles as kb
from fconcepts._kernels.smoothing import (
    trail_full,
    trail_new,
    trail_push,
    trail_room,
    trail_smooth,
)
from fconcepts._kernels.sparse_filter import sparse_model, sparse_start, sparse_step
from fconcepts.errors import InputError
from fconcepts.reference_sparse import SparseFilter
from small_models import models, source_model


def _two_starts():
    """Four states: 0 and 1 move (action 0, reward -1) to 2 and 3, where action 0 ends the
    episode with +10 from 2 and -10 from 3."""
    return source_model(4, 1, [0, 1, 2, 3], [0, 0, 0, 0], [2, 3, -1, -1], [-1.0, -1.0, 10.0, -10.0])


def _run(loc, n_ids, episode, done, a_end, r_end):
    """The kernel's filter along ``episode`` (the first id, then ``(a, r, id)`` steps), its
    trail pushed as the learner pushes it, then smoothed; the reference alike. Returns both
    run states, the counts recorded before smoothing and the reference's events."""
    state, ref, counts = _episodes(loc, n_ids, [(episode, done, a_end, r_end)])
    return state, ref.state, counts[0][0], ref.events


def _episodes(loc, n_ids, episodes):
    """:func:`_run` over several episodes (``(episode, done, a_end, r_end)`` each) in one
    trail, as the learner reuses it; the counts before and after each episode's smoothing."""
    m = loc.model.n_actions
    ib = loc.kernel_bundle(m)
    state = loc.start_state(n_ids, m)
    sb = kb.sparse_belief(loc.n_source_states)
    sm = sparse_model(ib, state)
    tr = trail_new(max(len(e) for e, *_ in episodes) + 1, loc.n_source_states, True)
    ref = SparseFilter(loc, loc.start_state(n_ids, m), Counter())
    counts = []
    for episode, done, a_end, r_end in episodes:
        s0, steps = episode[0], episode[1:]
        sparse_start(s0, sb, sm)
        trail_push(tr, sb, s0, -1, -1)
        ref.start(s0)
        for a, r, s in steps:
            c = sparse_step(a, r, s, m, sb, sm)
            if trail_full(tr, loc.n_source_states):
                tr = trail_room(tr, loc.n_source_states)
            trail_push(tr, sb, s, a, c)
            ref.step(a, r, s)
        before = state.belief.copy()
        trail_smooth(tr, m, sm, ib, done, a_end, r_end)
        ref.finish(done, a_end, r_end)
        counts.append((before, state.belief.copy()))
        assert tr.n[0] == 0 and tr.n[1] == 0 and not ref.trail  # emptied
        assert np.all(tr.g == 0.0)  # its scratch left zero
    return state, ref, counts


def test_an_episodes_end_reaches_its_start_by_hand():
    """Uniform prior on the four states, eps 0.1, no counts, pruning share 0.025.

    The start at id 0 expands the floor: 0.25 on each state, counted so. The step (-1) to id
    1 moves 0 to 2 and 1 to 3: 0.45 each (``(1 - eps) 0.25 / 0.5``), the floor 0.1.

    The episode ends with +10 from id 1: only state 2 ends so, so the last message is (1, 0),
    scaled to keep the tracked mass 0.9: (2, 0), and id 1's counts become 0.9 on state 2, 0 on
    3. Back to id 0: state 0 leads to 2 (message 2 times its emission 1), 1 to 3 (0), 2 and 3
    have no step of reward -1: (2, 0, 0, 0), scaled to keep the mass 1: (4, 0, 0, 0). Id 0's
    counts become 1 on state 0: what the end revealed reached the start.
    """
    loc = ident.localisation(_two_starts(), np.zeros((4, 1)), eps=0.1, c0=2.0, sparse=True,
                             prune=0.1, smooth=True)
    state, ref_state, before, events = _run(loc, 2, [0, (0, -1.0, 1)], True, 0, 10.0)
    np.testing.assert_allclose(before[0], [0.25] * 4)
    np.testing.assert_allclose(before[1], [0.0, 0.0, 0.45, 0.45])
    np.testing.assert_allclose(state.belief[0], [1.0, 0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(state.belief[1], [0.0, 0.0, 0.9, 0.0], atol=1e-15)
    assert state.smax[0] == pytest.approx(1.0) and state.smax[1] == pytest.approx(0.9)
    np.testing.assert_allclose(state.belief_floor, [0.0, 0.1])  # the floor's counts stay
    np.testing.assert_array_equal(state.belief_tot, [1.0, 1.0])
    assert events["smoothed"] == 2
    for got, want in zip(state, ref_state, strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("how", ["cut", "unseen end"])
def test_without_a_known_end_the_dynamics_alone_smooth(how):
    """Cut (no end), or ended with a reward no state ends with (+3): the last step keeps its
    counts, and its message is 1 on both tracked states. Back to id 0: states 0 and 1 lead to
    them, 2 and 3 do not: (1, 1, 0, 0), scaled to (2, 2, 0, 0); id 0's counts become 0.5 on 0
    and on 1."""
    loc = ident.localisation(_two_starts(), np.zeros((4, 1)), eps=0.1, c0=2.0, sparse=True,
                             prune=0.1, smooth=True)
    done, r_end = (False, 10.0) if how == "cut" else (True, 3.0)
    state, ref_state, before, events = _run(loc, 2, [0, (0, -1.0, 1)], done, 0, r_end)
    np.testing.assert_allclose(state.belief[0], [0.5, 0.5, 0.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(state.belief[1], before[1])
    assert events["smoothed"] == 1
    for got, want in zip(state, ref_state, strict=True):
        np.testing.assert_array_equal(got, want)


def test_a_single_tracked_state_and_a_broken_chain_keep_their_counts():
    """A start pinned on one state (the start-state prior with one start, the pruning share
    above the floor's eps) and the step from it, also on one state, keep their counts; a
    reward no state gives (the prior's fall-back, then on both states) breaks the chain, and
    the episode cut there, that step keeps its counts too: nothing is smoothed."""
    model = source_model(2, 1, [0, 1], [0, 0], [1, 0], [-1.0, -1.0])
    model = ident.SourceModel(model.n_states, model.n_actions, model.off, model.p, model.next,
                              model.r, model.visits, starts=np.array([1.0, 0.0]))
    loc = ident.localisation(model, np.zeros((2, 1)), eps=0.01, c0=2.0, sparse=True,
                             prune=0.5, start=True, smooth=True)
    state, ref_state, before, events = _run(loc, 3, [0, (0, -1.0, 1), (0, 7.0, 2)], False, 0,
                                            0.0)
    np.testing.assert_array_equal(state.belief, before)  # nothing to smooth
    assert events["smoothed"] == 0 and events["prior-fallback"] == 1
    for got, want in zip(state, ref_state, strict=True):
        np.testing.assert_array_equal(got, want)




@settings(max_examples=60, deadline=None)
@given(models(), st.integers(0, 2**32 - 1), st.floats(0.0, 0.45))
def test_smoothing_keeps_each_steps_mass_and_equals_the_reference(model, seed, prune):
    """Along random episodes of random ids, in one trail (a longer one first, so that a
    shorter one after it finds its messages and steps in the trail's room): the corrections
    move counts among each step's tracked states only (each id's tracked total stays, up to
    rounding), no count is negative, ``smax`` stays at or above every id's largest count, and
    the kernel equals the reference bit for bit (the trail grown on the way)."""
    rng = np.random.default_rng(seed)
    X, m = model.n_states, model.n_actions
    loc = ident.localisation(model, rng.normal(size=(X, m)), eps=0.1, c0=float(rng.uniform(
        0.5, 20.0)), sparse=True, prune=prune, expand=0.5, smooth=True)
    n_ids = 4
    episodes = []
    for length in sorted(rng.integers(0, 30, 3), reverse=True):
        episode = [int(rng.integers(n_ids))]
        for _ in range(int(length)):
            episode.append((int(rng.integers(m)), float(rng.choice([-1.0, -5.0, 7.0])),
                            int(rng.integers(n_ids))))
        episodes.append((episode, bool(rng.random() < 0.5), int(rng.integers(m)),
                         float(rng.choice([-1.0, -5.0]))))
    state, ref, counts = _episodes(loc, n_ids, episodes)
    for before, smoothed in counts:
        np.testing.assert_allclose(smoothed.sum(axis=1), before.sum(axis=1), rtol=1e-9,
                                   atol=1e-12)
    assert np.all(state.belief >= 0.0)
    assert np.all(state.smax >= state.belief.max(axis=1))
    for got, want in zip(state, ref.state, strict=True):
        np.testing.assert_array_equal(got, want)


def test_the_trail_grows_and_keeps_what_it_holds():
    """Room for a list of ``n_x`` more: a full trail's copy has twice the room, the same
    entries and the same steps."""
    tr = trail_new(20, 3, True)
    assert tr.x.shape[0] == 24 and tr.s.shape[0] == 21 and tr.g.shape[0] == 3
    assert trail_new(4, 3, False).x.shape[0] == 0
    sb = kb.sparse_belief(3)
    sb.x[:2], sb.w[:2], sb.e[:2], sb.n[0] = [2, 0], [0.25, 0.75], [1.5, 1.0], 2
    for _ in range(11):
        trail_push(tr, sb, 1, 0, 0)
    assert tr.n[1] == 22 and trail_full(tr, 3) and not trail_full(tr, 2)
    big = trail_room(tr, 3)
    assert big.x.shape[0] == 50 and not trail_full(big, 3)
    np.testing.assert_array_equal(big.x[:22], tr.x[:22])
    np.testing.assert_array_equal(big.w[:22], tr.w[:22])
    np.testing.assert_array_equal(big.e[:22], tr.e[:22])
    assert big.n is tr.n and big.off is tr.off


def test_smoothing_needs_the_sparse_filter():
    with pytest.raises(InputError, match="smoothing"):
        ident.localisation(_two_starts(), np.zeros((4, 1)), smooth=True)
