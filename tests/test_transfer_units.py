"""Hand-worked values and rejections of the transfer and identification wrappers
(:mod:`fconcepts.transfer`, :mod:`fconcepts.identification`): what the bit-for-bit comparison
with the reference cannot see, because the kernel and the reference read the same wrapper
output. Written for the mutation check (docs/mutation.md); fast with numba's JIT disabled."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from fconcepts import identification as ident
from fconcepts._kernels import bundles as kb
from fconcepts._kernels.advice import (
    HANDOVER_EXPLORE,
    HANDOVER_SEED,
    LEVEL_FLAT,
    PAD,
    QUERY_GIVEN,
    advice_row,
    advising_concept,
    nearest_concept,
)
from fconcepts._kernels.identification import (
    IDENT_LOCALISE,
    IDENT_NONE,
    IDENT_SIGNATURE,
    belief_sample,
    filter_start,
    filter_step,
    signature_concept,
)
from fconcepts.errors import InputError
from fconcepts.hierarchy import HierarchyArrays
from fconcepts.identification import SourceModel
from fconcepts.learning import LearnerConfig, QLearner
from fconcepts.transfer import PolicyReuse, TransferPolicy, concept_blocks
from fconcepts.worlds import FiniteWorld

Arrays = HierarchyArrays  # the flat form the transfer kernel reads


def three_levels(m=2):
    """Concepts: level 1 rows 0-2, level 2 rows 3-4, level 3 row 5 (the top)."""
    q = np.arange(6 * m, dtype=float).reshape(6, m) / 10.0
    return Arrays(q, np.full((6, m), 0.5), q * 2.0, np.array([0, 3, 5, 6]), 5)


def world(S=3, m=2):
    ns = np.tile(np.arange(S)[:, None], (1, m))
    return FiniteWorld.from_deterministic(ns, -np.ones((S, m)), np.zeros((S, m), bool),
                                          np.full(S, 1.0 / S))


def hierarchy(*levels):
    """A stand-in hierarchy: per level, the source states each concept covers."""
    lv = [SimpleNamespace(concepts=[SimpleNamespace(states=np.array(g, np.int64)) for g in lev])
          for lev in levels]
    return SimpleNamespace(levels=lv, n_levels=len(lv))


def chain_model():
    """Source states 0, 1, 2 and two actions: (0, 0) -> 1 r -1 (3 times) or -> end r 10 (once);
    (0, 1) -> 0 r -5 (twice); (1, 0) -> 2 r -1 (4 times); state 2 never acted."""
    return SourceModel.from_log([0, 0, 0, 1], [0, 0, 1, 0], [1, -1, 0, 2],
                                [-1.0, 10.0, -5.0, -1.0], [3, 1, 2, 4], 3, 2)


# -- transfer.py -----------------------------------------------------------------------------

def test_policy_reads_its_hierarchy_and_initial_values():
    arr = three_levels()
    p = TransferPolicy(arr)
    assert p.arrays is arr and p.n_levels == 3 and p.n_actions == 2
    np.testing.assert_array_equal(p.initial_q(), arr.action_values[5])
    np.testing.assert_array_equal(TransferPolicy(arr, init="zero").initial_q(), [0.0, 0.0])
    assert TransferPolicy(SimpleNamespace(to_arrays=lambda: arr)).arrays is arr
    assert TransferPolicy(arr, handover=True).handover == "seed"
    assert TransferPolicy(arr, handover=False).handover == "off"


@pytest.mark.parametrize("kwargs, match", [
    ({"levels": "deep"}, "levels must be one of"),
    ({"init": "random"}, "init must be 'top' or 'zero'"),
    ({"tau": 0.0}, "transfer tau must be positive"),
    ({"tau": -1.0}, "transfer tau must be positive"),
    ({"tau": float("nan")}, "transfer tau must be positive"),
    ({"tau": float("inf")}, "transfer tau must be positive"),
    ({"advise_visits": 2.0}, "advise_visits must be a positive integer"),
    ({"advise_visits": -1}, "advise_visits must be a positive integer"),
])
def test_policy_rejects_bad_options(kwargs, match):
    with pytest.raises(InputError, match=match):
        TransferPolicy(three_levels(), **kwargs)


def test_policy_levels_and_advice_length_limits():
    arr = three_levels()
    with pytest.raises(InputError, match="the hierarchy has no level"):
        TransferPolicy(arr._replace(level_offsets=np.array([0])))
    assert TransferPolicy(arr, advise_visits=3).advice_bundle(world()).advise_visits == 3
    assert TransferPolicy(arr, advise_visits=1).advice_bundle(world()).advise_visits == 1
    loc = ident.localisation(chain_model(), np.zeros((3, 2)))
    assert TransferPolicy(arr, advise_visits=7, identification=loc).advise_visits == 7
    sig = ident.Identification(IDENT_SIGNATURE)
    with pytest.raises(InputError, match="only localisation can advise beyond"):
        TransferPolicy(arr, advise_visits=4, identification=sig)


def test_advice_bundle_holds_the_hierarchy_and_the_schedule():
    arr = three_levels()
    b = TransferPolicy(arr, tau=0.25, levels="flat", fade=True, handover="explore",
                       advise_visits=2).advice_bundle(world())
    assert b.H == 3 and b.top == 5 and b.tau == 0.25 and b.level_mode == LEVEL_FLAT
    assert b.advise_visits == 2 and b.fade is True and b.handover == HANDOVER_EXPLORE
    # one block per level: its centres by action, then its weights 1 / (U + 1), each row the
    # level's concepts rounded up to PAD (padding: centre 0, weight 1, never compared)
    np.testing.assert_array_equal(b.block_offsets, [0, 2 * 2 * PAD, 4 * 2 * PAD, 6 * 2 * PAD])
    for lv, (lo, hi) in enumerate([(0, 3), (3, 5), (5, 6)]):
        block = b.centers[b.block_offsets[lv]:b.block_offsets[lv + 1]].reshape(4, PAD)
        np.testing.assert_array_equal(block[:2, :hi - lo], arr.center_q[lo:hi].T)
        np.testing.assert_array_equal(block[2:, :hi - lo], np.full((2, hi - lo), 1.0 / 1.5))
        assert np.all(block[:2, hi - lo:] == 0.0) and np.all(block[2:, hi - lo:] == 1.0)
    np.testing.assert_array_equal(b.action_values, arr.action_values)
    np.testing.assert_array_equal(b.level_offsets, [0, 3, 5, 6])
    assert b.query_q.shape == (0, 2) and b.query_mode == 0
    d = TransferPolicy(arr, handover="seed").advice_bundle(world())
    assert d.tau == 0.0 and d.advise_visits == 3 and d.fade is False
    assert d.handover == HANDOVER_SEED and d.level_mode == 0


def test_advice_bundle_checks_actions_and_query_points():
    arr = three_levels()
    with pytest.raises(InputError, match="the hierarchy has 2 actions, the world 3"):
        TransferPolicy(arr).advice_bundle(world(m=3))
    with pytest.raises(InputError, match="the hierarchy has 2 actions, the world 1"):
        TransferPolicy(arr).advice_bundle(world(m=1))
    qq, qu = np.ones((3, 2)), np.zeros((3, 2))
    b = TransferPolicy(arr, query_points=(qq, qu)).advice_bundle(world())
    assert b.query_mode == QUERY_GIVEN
    np.testing.assert_array_equal(b.query_q, qq)
    for bad in ((np.ones((2, 2)), np.zeros((2, 2))), (np.ones((4, 2)), np.zeros((4, 2))),
                (qq, np.zeros((3, 1))), (qq, np.zeros((4, 2)))):
        with pytest.raises(InputError, match=r"query_points must both have shape \(3, 2\)"):
            TransferPolicy(arr, query_points=bad).advice_bundle(world())


def test_start_run_makes_fresh_state_and_checks_a_continued_run():
    arr = three_levels()
    loc = ident.localisation(chain_model(), np.zeros((3, 2)))
    policy = TransferPolicy(arr, identification=loc)
    run = policy.start_run(world(), 4)
    assert run.ident.mode == IDENT_LOCALISE and run.state.belief.shape == (4, 3)
    assert run.n_ids == 4 and run.n_world_states == 3
    np.testing.assert_array_equal(run.initial_q(), arr.action_values[5])
    assert policy.start_run(world(), 4).state.belief is not run.state.belief
    assert run.start_run(world(), 4) is run
    for w, n in ((world(S=4), 4), (world(S=2), 4), (world(), 5), (world(), 3),
                 (world(m=3), 4), (world(m=1), 4)):  # one mismatch at a time
        with pytest.raises(InputError, match="this transfer run belongs to"):
            run.start_run(w, n)
    plain = TransferPolicy(arr).start_run(world(), 4)
    assert plain.ident.mode == IDENT_NONE and plain.state.belief.size == 0


@pytest.mark.parametrize("psi, upsilon", [(-0.1, 0.5), (1.1, 0.5), (0.5, -0.1), (0.5, 1.1)])
def test_policy_reuse_rejects_probabilities_outside_0_1(psi, upsilon):
    with pytest.raises(InputError, match="must lie in"):
        PolicyReuse(np.zeros(3, np.int64), psi=psi, upsilon=upsilon)


def test_policy_reuse_accepts_the_bounds():
    for psi, upsilon in ((0.0, 0.0), (1.0, 1.0)):
        r = PolicyReuse(np.zeros(3, np.int64), psi=psi, upsilon=upsilon)
        assert (r.psi, r.upsilon) == (psi, upsilon)


# -- identification.py -----------------------------------------------------------------------

def test_source_model_of_the_chain():
    mod = chain_model()
    np.testing.assert_array_equal(mod.off, [0, 2, 3, 4, 4, 4, 4])
    np.testing.assert_array_equal(mod.next, [-1, 1, 0, 2])  # (0, 0): sorted by next id
    np.testing.assert_array_equal(mod.r, [10.0, -1.0, -5.0, -1.0])
    np.testing.assert_array_equal(mod.p, [0.25, 0.75, 1.0, 1.0])
    np.testing.assert_array_equal(mod.visits, [[4, 2], [4, 0], [0, 0]])
    mu, var = mod.mean_reward()
    np.testing.assert_allclose(mu[0], [0.25 * 10 - 0.75, -5.0])
    np.testing.assert_allclose(var[0, 0], 0.25 * 100 + 0.75 - 1.75 ** 2)
    assert var[0, 1] == 0.0 and np.isnan(mu[2]).all() and np.isnan(var[1, 1])


def test_source_model_drops_unseen_and_merges_repeated_outcomes():
    mod = SourceModel.from_log([0, 0, 0, 0], [0, 0, 0, 0], [1, 1, 1, 0], [-1.0, -1.0, 2.0, 2.0],
                               [2, 3, 0, 5], 2, 1)
    np.testing.assert_array_equal(mod.off, [0, 2, 2])
    np.testing.assert_array_equal(mod.next, [0, 1])
    np.testing.assert_array_equal(mod.p, [0.5, 0.5])  # 5 of (0, 2.0), 2 + 3 of (1, -1)


def test_source_model_from_outcome_counts_reads_the_percept():
    """World: states 0, 1, 2; one action; 0 -> 1 (r -1), 1 -> 2 (r 4, ends), 2 -> 2 (r 0).
    The source sees world states 1 and 2 as one id (1)."""
    w = FiniteWorld.from_deterministic(np.array([[1], [2], [2]]), np.array([[-1.0], [4.0], [0.0]]),
                                       np.array([[False], [True], [False]]), np.ones(3) / 3)
    mod = SourceModel.from_outcome_counts(w, np.array([0, 1, 1]), np.array([2, 3, 1]))
    assert mod.n_states == 2 and mod.n_actions == 1
    np.testing.assert_array_equal(mod.off, [0, 1, 3])
    np.testing.assert_array_equal(mod.next, [1, -1, 1])
    np.testing.assert_array_equal(mod.r, [-1.0, 4.0, 0.0])
    np.testing.assert_array_equal(mod.p, [1.0, 0.75, 0.25])
    for bad in (np.array([2, 3]), np.array([2, 3, 1, 1])):
        with pytest.raises(InputError, match=r"one entry per outcome \(3\)"):
            SourceModel.from_outcome_counts(w, np.array([0, 1, 1]), bad)


def test_model_split_by_reward():
    rew, off, nxt, p = ident._by_reward(chain_model())
    np.testing.assert_array_equal(rew, [-5.0, -1.0])  # non-final rewards only
    X, m = 3, 2
    assert off.size == rew.size * m * X + 1
    # class -1 (c = 1), action 0: x = 0 -> [1], x = 1 -> [2]; class -5 (c = 0), action 1: x = 0
    for c, a, x, want in ((1, 0, 0, [1]), (1, 0, 1, [2]), (0, 1, 0, [0]), (0, 0, 0, []),
                          (1, 1, 0, [])):
        row = (c * m + a) * X + x
        np.testing.assert_array_equal(nxt[off[row]:off[row + 1]], want)
    np.testing.assert_array_equal(p, [1.0, 0.75, 1.0])


def test_model_split_gives_up_beyond_the_reward_classes(monkeypatch):
    monkeypatch.setattr(ident, "MAX_REWARD_CLASSES", 2)
    assert ident._by_reward(chain_model())[0].size == 2  # 2 classes: still split
    monkeypatch.setattr(ident, "MAX_REWARD_CLASSES", 1)
    rew, off, nxt, p = ident._by_reward(chain_model())
    assert rew.size == 0 and off.tolist() == [0] and nxt.size == 0 and p.size == 0
    assert off.dtype == np.int64 and nxt.dtype == np.int64


def test_concept_norms_and_scaled_values():
    h = hierarchy([[0, 1], []], [[0, 1]])
    Q = np.array([[3.0, 4.0], [0.0, 1.0], [9.0, 9.0]])
    np.testing.assert_allclose(ident.concept_norms(h, Q), [3.0, 1.0, 3.0])
    arr = three_levels()._replace(action_values=np.ones((3, 2)))
    np.testing.assert_array_equal(ident.scaled_arrays(arr, [2.0, 3.0, 4.0]).action_values,
                                  [[2, 2], [3, 3], [4, 4]])


def test_reward_signatures_hand_worked():
    """Concept 0 covers states 0 and 1, concept 1 nothing, concept 2 state 1 (the chain)."""
    mean, var, logprior = ident.reward_signatures(hierarchy([[0, 1], [], [1]]), chain_model())
    mu0 = 0.25 * 10 - 0.75  # state 0, action 0
    m0 = (mu0 - 1.0) / 2
    np.testing.assert_allclose(mean[0], [m0, -5.0])
    v00 = 0.25 * 100 + 0.75 - mu0 ** 2  # within state 0
    np.testing.assert_allclose(var[0, 0], ((v00 + (mu0 - m0) ** 2) + (mu0 - m0) ** 2) / 2)
    assert var[0, 1] == 0.0  # only state 0 tried action 1
    np.testing.assert_allclose(mean[1], [m0, -5.0])  # covers nothing: the overall means
    np.testing.assert_allclose(var[1], [1e4, 1e4])
    np.testing.assert_allclose(mean[2], [-1.0, -5.0])  # action 1 untried: the overall mean
    np.testing.assert_allclose(var[2], [0.0, 1e4])
    np.testing.assert_allclose(logprior, np.log([2.0, 1.0, 1.0]))


def test_signature_identification_options():
    h = hierarchy([[0, 1], [2]], [[0, 1, 2]])
    sig = ident.signature_identification(h, chain_model(), level=2, noise_var=0.5)
    assert sig.mode == IDENT_SIGNATURE and sig.sig_level == 2 and sig.noise_var == 0.5
    b = sig.kernel_bundle(2)
    assert b.sig_level == 2 and b.noise_var == 0.5 and b.sig_mean.shape == (3, 2)
    st = sig.start_state(4, 2)
    assert st.rsum.shape == (4, 2) and st.rsq.shape == (4, 2) and st.belief.size == 0
    for kw, match in (({"level": 0}, "level must lie in 1..2"), ({"level": 3}, "level must"),
                      ({"noise_var": 0.0}, "noise_var must be positive"),
                      ({"noise_var": -1.0}, "noise_var must be positive")):
        with pytest.raises(InputError, match=match):
            ident.signature_identification(h, chain_model(), **kw)


def test_localisation_prior_options_and_checks():
    mod, Q = chain_model(), np.arange(6.0).reshape(3, 2)
    loc = ident.localisation(mod, Q, eps=0.1, c0=2.0, kappa=0.5, sample=True, gate=0.3)
    np.testing.assert_array_equal(loc.prior, [0.5, 0.5, 0.0])  # uniform over tried states
    assert (loc.eps, loc.c0, loc.kappa, loc.sample, loc.gate) == (0.1, 2.0, 0.5, True, 0.3)
    assert loc.n_source_states == 3 and ident.Identification().n_source_states == 0
    given = ident.localisation(mod, Q, prior=np.array([1.0, 0.0, 3.0]))
    np.testing.assert_array_equal(given.prior, [0.25, 0.0, 0.75])
    small = ident.localisation(mod, Q, prior=np.array([0.25, 0.0, 0.25]))
    np.testing.assert_array_equal(small.prior, [0.5, 0.0, 0.5])
    b = loc.kernel_bundle(2)
    assert b.mode == IDENT_LOCALISE and b.sample and b.gate == 0.3 and b.kappa == 0.5
    np.testing.assert_array_equal(b.src_q, Q)
    for m in (1, 3):
        with pytest.raises(InputError, match="another number of actions"):
            loc.kernel_bundle(m)
    st = loc.start_state(5, 2)
    assert st.belief.shape == (5, 3) and st.belief_tot.shape == (5,) and st.rsum.size == 0
    assert ident.localisation(mod, Q, c0=0.5, kappa=0.5, eps=0.01).c0 == 0.5
    for kw in ({"eps": 1.0}, {"eps": 1.5}, {"eps": 0.0}, {"eps": -0.1}, {"c0": 0.0},
               {"c0": -1.0}, {"kappa": 0.0}, {"kappa": -1.0}):
        with pytest.raises(InputError, match="need 0 < eps < 1, c0 > 0, kappa > 0"):
            ident.localisation(mod, Q, **kw)
    for gate in (-0.1, 1.1):
        with pytest.raises(InputError, match="gate must lie in"):
            ident.localisation(mod, Q, gate=gate)
    assert ident.localisation(mod, Q, gate=1.0).gate == 1.0
    for bad in (np.zeros((3, 3)), np.zeros((3, 1)), np.zeros((2, 2))):
        with pytest.raises(InputError, match="source_Q must match the model"):
            ident.localisation(mod, bad)
    for prior in (np.ones(2), np.ones(4), np.array([1.0, -1.0, 1.0]), np.zeros(3)):
        with pytest.raises(InputError, match="prior must hold one non-negative weight"):
            ident.localisation(mod, Q, prior=prior)


def test_model_matching_over_two_levels():
    """Level 2's single concept covers states 0 and 1; state 2 stays its own abstract state."""
    h = hierarchy([[0], [1]], [[0, 1]])
    abs_model, label = ident.abstract_model(h, chain_model(), level=2)
    np.testing.assert_array_equal(label, [0, 0, 1])
    np.testing.assert_array_equal(abs_model.visits, [[8, 2], [0, 0]])
    # (c0, 0): 3 x (-> c0, -1) of state 0, 4 x (-> state 2 = abstract 1, -1), 1 x end (10)
    np.testing.assert_array_equal(abs_model.next, [-1, 0, 1, 0])
    np.testing.assert_allclose(abs_model.p, [1 / 8, 3 / 8, 4 / 8, 1.0])
    Q = np.array([[1.0, 2.0], [3.0, 6.0], [5.0, 5.0]])
    mm = ident.model_matching(h, chain_model(), Q, level=2, eps=0.2)
    np.testing.assert_allclose(mm.src_q, [[2.0, 4.0], [5.0, 5.0]])
    np.testing.assert_array_equal(mm.prior, [1.0, 0.0])  # abstract 1 was never tried
    assert mm.eps == 0.2
    for level in (0, 3):
        with pytest.raises(InputError, match="level must lie in 1..2"):
            ident.abstract_model(h, chain_model(), level=level)


def test_a_localising_run_fills_its_own_state():
    """One learn call with localisation: the filter ran on every step (its visit counts add up
    to the steps plus the episodes' starts), and each filter is a distribution."""
    mod = SourceModel.from_log([0, 1], [0, 0], [1, 0], [-1.0, -1.0], [1, 1], 2, 1)
    w = FiniteWorld.from_deterministic(np.array([[1], [0]]), -np.ones((2, 1)),
                                       np.zeros((2, 1), bool), np.array([1.0, 0.0]))
    arr = Arrays(np.ones((1, 1)), np.zeros((1, 1)), np.ones((1, 1)), np.array([0, 1]), 0)
    policy = TransferPolicy(arr, identification=ident.localisation(mod, np.zeros((2, 1))))
    res = QLearner(w, np.array([1, 0]), LearnerConfig(max_steps=5)).learn(2, seed=0,
                                                                           transfer=policy)
    st = res.transfer_run.state
    assert res.lengths.sum() == 10 and st.belief_tot.sum() == 12  # no step ends an episode
    np.testing.assert_allclose(st.belief.sum(axis=1), st.belief_tot)


def test_source_model_keeps_pairs_apart_that_share_an_outcome():
    """(0, 0) and (1, 0) both go to 1 with -1: two outcome lists, not one merged entry."""
    mod = SourceModel.from_log([0, 1], [0, 0], [1, 1], [-1.0, -1.0], [1, 3], 2, 1)
    np.testing.assert_array_equal(mod.off, [0, 1, 2])
    np.testing.assert_array_equal(mod.p, [1.0, 1.0])
    np.testing.assert_array_equal(mod.visits, [[1], [3]])


def test_reward_variance_is_never_negative():
    """Two outcomes with the same reward 0.7 (1 and 2 times): sum p r^2 - (sum p r)^2 rounds
    to -5.6e-17; the variance is 0."""
    mod = SourceModel.from_log([0, 0], [0, 0], [0, 1], [0.7, 0.7], [1, 2], 2, 1)
    _, var = mod.mean_reward()
    assert var[0, 0] == 0.0


def test_model_split_by_reward_takes_up_to_64_rewards():
    for n, split in ((64, True), (65, False)):
        r = np.arange(n, dtype=float)
        mod = SourceModel.from_log(np.zeros(n, int), np.zeros(n, int), np.zeros(n, int), r,
                                   np.ones(n), 1, 1)
        assert (ident._by_reward(mod)[0].size == n) is split
    assert ident.MAX_REWARD_CLASSES == 64


def test_filter_fallback_to_the_prior_keeps_the_emission():
    """No source state explains r = 7: the prediction is the prior [1/2, 1/2], and id 0's soft
    counts [0, 2] still weigh it, E = [1, 1 + 2 / (c0 prior)] = [1, 5] (c0 = 1)."""
    mod = SourceModel.from_log([0, 1], [0, 0], [0, 1], [-1.0, 1.0], [3, 2], 2, 1)
    loc = ident.localisation(mod, np.zeros((2, 1)), c0=1.0, eps=0.1)
    bundle, state = loc.kernel_bundle(1), loc.start_state(1, 1)
    state.belief[0] = [0.0, 2.0]
    filt = np.array([1.0, 0.0])
    filter_step(filt, 0, 7.0, 0, 1, bundle, state, np.empty(2))
    np.testing.assert_allclose(filt, [1 / 6, 5 / 6], rtol=1e-15)
    np.testing.assert_allclose(state.belief[0], [1 / 6, 2 + 5 / 6], rtol=1e-15)


def two_concepts(delta):
    """Level 1 of two concepts about the point q = (0.6, 0.8): A = q + (0, 1) differs by 1 in
    action 1, B = q - (delta, 0) by delta in action 0; both certain (U = 0)."""
    c = np.array([[0.6, 1.8], [0.6 - delta, 0.8]])
    return Arrays(c, np.zeros((2, 2)), c, np.array([0, 2]), 0)


# With weights w = 1 / (u + 1) of the point, A is w1 away and B delta * w0: A is nearer iff
# w1 / w0 < delta. With u = (3, 7), w1 / w0 = 4 / 8 = 0.5: A at delta = 0.52, B at 0.45.
# (1 / (u + 2) makes the ratio 0.56, 1 / (u - 1) 0.33, u + 1 and u + 2 above 1, and a u
# of U * L instead of U / L 0.43: each changes one of the two answers.)
@pytest.mark.parametrize("delta, want", [(0.52, 0), (0.45, 1)])
def test_query_points_weigh_the_distance_by_their_uncertainty(delta, want):
    policy = TransferPolicy(two_concepts(delta), query_points=(np.array([[0.6, 0.8]]),
                                                               np.array([[3.0, 7.0]])))
    z = np.zeros((1, 2))
    tables = kb.Tables(z, z, np.zeros((1, 2), np.int64), z, z)
    got = advising_concept(0, 0, 0, tables, policy.advice_bundle(world(S=1)), np.empty(2),
                           np.empty(2), np.empty(2))
    assert got == want


@pytest.mark.parametrize("delta, want", [(0.52, 0), (0.45, 1)])
def test_the_own_point_weighs_the_distance_by_its_uncertainty(delta, want):
    """The target's own point of Q = (3, 4), U = (15, 35): L = 5, q = (0.6, 0.8), u = U / L =
    (3, 7) (eq. 6), the weights of the test above."""
    tables = kb.Tables(np.array([[3.0, 4.0]]), np.array([[15.0, 35.0]]),
                       np.ones((1, 2), np.int64), np.zeros((1, 2)), np.zeros((1, 2)))
    advice = TransferPolicy(two_concepts(delta)).advice_bundle(world(S=1))
    got = advising_concept(0, 0, 0, tables, advice, np.empty(2), np.empty(2), np.empty(2))
    assert got == want


def one_level(c, u):
    """The lookup's block of a single level of concepts ``c`` (uncertainties ``u``)."""
    centers, blocks = concept_blocks(c, u, np.array([0, len(c)]))
    return blocks[1] // (2 * c.shape[1]), centers


def test_nearest_concept_ties_go_to_the_lowest_row():
    c = np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])  # rows 1 and 2 equally near
    p, centers = one_level(c, np.zeros((3, 2)))
    got = nearest_concept(np.array([1.0, 0.0]), np.ones(2), 0, 3, 0, p, centers, np.empty(p))
    assert got == 1


def test_advice_row_of_localisation_is_the_posterior_mean():
    mod = SourceModel.from_log([0, 1], [0, 0], [1, 0], [-1.0, -1.0], [1, 1], 2, 1)
    loc = ident.localisation(mod, np.array([[1.0], [3.0]]))
    arr = Arrays(np.ones((1, 1)), np.zeros((1, 1)), np.ones((1, 1)), np.array([0, 1]), 0)
    w = world(S=1, m=1)
    advice, bundle, state = TransferPolicy(arr, identification=loc).start_run(w, 1).bundles()
    z = np.zeros((1, 1))
    tables = kb.Tables(z, z, np.zeros((1, 1), np.int64), z, z)
    scratch = kb.Scratch(np.empty(1), np.empty(1), np.empty(1), np.empty(1), np.empty(1),
                         np.array([0.25, 0.75]), np.empty(2))
    assert advice_row(0, 0, 0, tables, advice, bundle, state, scratch) == -1
    np.testing.assert_allclose(scratch.adv, [0.25 * 1 + 0.75 * 3])


def test_documented_defaults():
    """docs/identification.md: eps = 0.05, c0 = 1000, kappa = 1, the posterior mean, no gate;
    the signature on level 1 with sigma0^2 = 1; model matching on level 1. An Identification
    left at its defaults is the paper's lookup, the same bundle as no identification."""
    mod = chain_model()
    loc = ident.localisation(mod, np.zeros((3, 2)))
    assert (loc.eps, loc.c0, loc.kappa, loc.sample, loc.gate) == (0.05, 1000.0, 1.0, False, 0.0)
    h = hierarchy([[0], [1, 2]], [[0, 1, 2]])
    sig = ident.signature_identification(h, mod)
    assert (sig.sig_level, sig.noise_var) == (1, 1.0)
    assert ident.abstract_model(h, mod)[0].n_states == 2  # level 1's two concepts
    assert ident.model_matching(h, mod, np.zeros((3, 2))).prior.size == 2
    for mode in (IDENT_NONE, 3):  # the lookup, or a mode this version does not know
        st = ident.Identification(mode).start_state(4, 2)
        assert st.rsum.size == 0 and st.belief.size == 0 and st.belief_tot.size == 0
    got, want = ident.Identification().kernel_bundle(2), kb.no_identification(2)
    for f in want._fields:
        g, w = getattr(got, f), getattr(want, f)
        assert type(g) is type(w) and np.shape(g) == np.shape(w) and np.array_equal(g, w), f


def test_nearest_concept_keeps_differences_below_one():
    """Squared distances 2e-20 (row 0) and 1e-20 (row 1): row 1 is nearer, however small."""
    c = np.array([[1.0, np.sqrt(2e-20)], [1.0, 1e-10]])
    p, centers = one_level(c, np.zeros((2, 2)))
    got = nearest_concept(np.array([1.0, 0.0]), np.ones(2), 0, 2, 0, p, centers, np.empty(p))
    assert got == 1


def test_signature_clamps_a_spread_rounded_below_zero_to_zero():
    """Three rewards of 0.1: rsq / n - rbar^2 rounds below 0, and counts as 0. Concepts A (v =
    1) and B (v = 2): ll_A = lp_A - 1.5 s2, ll_B = lp_B - 1.5 (log 2 + s2 / 2). With s2 = 0
    and log priors (0, 1), A wins (0 > -0.04), where a spread of +1 would make B win; with
    (0, 1.3), B wins (0.26 > 0), where a spread of -1 would make A win."""
    rsum, rsq = np.array([[0.1 + 0.1 + 0.1]]), np.array([[0.01 + 0.01 + 0.01]])
    assert rsq[0, 0] / 3 - (rsum[0, 0] / 3) ** 2 < 0.0
    state = kb.IdentState(rsum, rsq, np.zeros((0, 0)), np.zeros(0))
    for lp_b, want in ((1.0, 0), (1.3, 1)):
        sig = ident.Identification(IDENT_SIGNATURE, noise_var=1.0,
                                   sig_mean=np.full((2, 1), 0.1),
                                   sig_var=np.array([[0.0], [1.0]]),
                                   sig_logprior=np.array([0.0, lp_b]))
        assert signature_concept(0, np.array([[3]]), state, 0, 2, sig.kernel_bundle(1)) == want


def test_advice_is_scored_in_a_one_state_world():
    """One world state, action 0 optimal and advised: every advised step is counted optimal."""
    w = FiniteWorld.from_outcomes([[[(1.0, 0, 1.0, False)], [(1.0, 0, 0.0, False)]]], [1.0])
    av = np.array([[1.0, 0.0]])
    arr = Arrays(av, np.zeros((1, 2)), av, np.array([0, 1]), 0)
    res = QLearner(w, config=LearnerConfig(max_steps=3)).learn(
        1, seed=0, transfer=TransferPolicy(arr, tau=1e-3, advise_visits=1),
        optimal=np.array([[True, False]]))
    assert res.advised[0] == 1 and res.advised_optimal[0] == 1
    np.testing.assert_array_equal(res.level_optimal, [0, 1])


def test_source_model_normalises_fractional_counts():
    """Counts need not be integers (the abstract model pools p x visits): 0.25 and 0.25 of
    one pair are probabilities 1/2 each."""
    mod = SourceModel.from_log([0, 0], [0, 0], [0, 1], [-1.0, -1.0], [0.25, 0.25], 2, 1)
    np.testing.assert_array_equal(mod.p, [0.5, 0.5])
    np.testing.assert_array_equal(mod.visits, [[0.5], [0.0]])


def test_signature_weighs_the_spread_of_the_rewards():
    """Rewards -1 and 3 in (s, a): mean 1, spread 4. Concepts of mean 1: A with no spread (v =
    1), B with spread 3 (v = 4). The spread makes B likelier: -(log 4 + 4 / 4) > -(0 + 4 / 1);
    without it A would win (0 > -log 4)."""
    state = kb.IdentState(np.array([[2.0]]), np.array([[10.0]]), np.zeros((0, 0)), np.zeros(0))
    sig = ident.Identification(IDENT_SIGNATURE, noise_var=1.0, sig_mean=np.ones((2, 1)),
                               sig_var=np.array([[0.0], [3.0]]), sig_logprior=np.zeros(2))
    assert signature_concept(0, np.array([[2]]), state, 0, 2, sig.kernel_bundle(1)) == 1


def test_source_model_merges_repeats_in_any_pair():
    """Pair (1, 0) seen twice going to 0 with -1 (counts 1 and 3) and once to 1 with -1."""
    mod = SourceModel.from_log([0, 1, 1, 1], [0, 0, 0, 0], [1, 0, 0, 1], [2.0, -1.0, -1.0, -1.0],
                               [2, 1, 3, 4], 2, 1)
    np.testing.assert_array_equal(mod.off, [0, 1, 3])
    np.testing.assert_array_equal(mod.next, [1, 0, 1])
    np.testing.assert_array_equal(mod.p, [1.0, 0.5, 0.5])


def test_model_matching_prior_counts_a_state_tried_once():
    """An abstract state tried once has prior mass like one tried often."""
    mod = SourceModel.from_log([0, 1], [0, 0], [1, 0], [-1.0, -1.0], [5, 1], 2, 1)
    mm = ident.model_matching(hierarchy([[0], [1]]), mod, np.zeros((2, 1)))
    np.testing.assert_array_equal(mm.prior, [0.5, 0.5])


def test_emission_is_tempered_by_kappa():
    """Fresh start with soft counts [0, 2] of id 0 (c0 = 1, prior 1/2 each): E = [1, 5];
    kappa = 2 weighs the start by E^2 = [1, 25]."""
    mod = SourceModel.from_log([0, 1], [0, 0], [0, 1], [-1.0, 1.0], [3, 2], 2, 1)
    loc = ident.localisation(mod, np.zeros((2, 1)), c0=1.0, kappa=2.0)
    bundle, state = loc.kernel_bundle(1), loc.start_state(1, 1)
    state.belief[0] = [0.0, 2.0]
    filt = np.empty(2)
    filter_start(0, bundle, state, filt)
    np.testing.assert_allclose(filt, [1 / 26, 25 / 26], rtol=1e-15)


@pytest.mark.parametrize("b, u, x", [
    ([0.3, 0.3], 0.9, 1),  # the total falls short of u: the last state, which has mass
    ([0.5, 0.0, 0.0], 0.9, 0),  # ... or the last one before it with mass
])
def test_posterior_sampling_beyond_the_total_takes_the_last_state_with_mass(b, u, x):
    src_q = np.arange(len(b), dtype=float)[:, None]
    out = np.empty(1)
    belief_sample(np.array(b), src_q, out, u)
    assert out[0] == x


def test_signature_weighs_a_spread_below_one():
    """Rewards 1 +- sqrt(1/2) (rsum 2, rsq 3): spread 1/2. A (v = 1) and B (v = 4), log priors
    0 and 1.2: ll_A - ll_B = -1.2 + log 4 - (1 - 1/4) s2 = -0.19 at s2 = 1/2 (B), +0.19 at
    s2 = 0 (A)."""
    state = kb.IdentState(np.array([[2.0]]), np.array([[3.0]]), np.zeros((0, 0)), np.zeros(0))
    sig = ident.Identification(IDENT_SIGNATURE, noise_var=1.0, sig_mean=np.ones((2, 1)),
                               sig_var=np.array([[0.0], [3.0]]),
                               sig_logprior=np.array([0.0, 1.2]))
    assert signature_concept(0, np.array([[2]]), state, 0, 2, sig.kernel_bundle(1)) == 1


def test_rewards_half_a_unit_apart_are_different_rewards():
    """x0 gives -1, x1 gives -0.5 (one action, self-loops): seeing -1 predicts x0 only."""
    mod = SourceModel.from_log([0, 1], [0, 0], [0, 1], [-1.0, -0.5], [1, 1], 2, 1)
    loc = ident.localisation(mod, np.zeros((2, 1)), eps=0.1)
    bundle, state = loc.kernel_bundle(1), loc.start_state(1, 1)
    filt = np.array([0.5, 0.5])
    filter_step(filt, 0, -1.0, 0, 1, bundle, state, np.empty(2))
    np.testing.assert_allclose(filt, [0.95, 0.05], rtol=1e-15)


def uniform_filter_run(gate, src_q):
    """A one-state target whose filter over two self-looping source states stays (1/2, 1/2)
    (the same reward -1 everywhere); advised steps of 6 with this gate."""
    mod = SourceModel.from_log([0, 1], [0, 0], [0, 1], [-1.0, -1.0], [1, 1], 2, 2)
    w = FiniteWorld.from_deterministic(np.zeros((1, 2), int), -np.ones((1, 2)),
                                       np.zeros((1, 2), bool), np.ones(1))
    arr = Arrays(np.eye(2), np.zeros((2, 2)), np.eye(2), np.array([0, 2]), 0)
    loc = ident.localisation(mod, np.array(src_q), gate=gate)
    policy = TransferPolicy(arr, identification=loc, advise_visits=100)
    return QLearner(w, config=LearnerConfig(max_steps=6)).learn(1, seed=0,
                                                               transfer=policy).advised[0]


def test_gate_counts_the_first_greedy_action_of_a_tie():
    """Source values (1, 1) (a tie: greedy action 0) and (0, 1) (action 1): each greedy action
    has mass 1/2, so a gate of 1/2 advises (at the gate, not only above it) and 0.75 never."""
    src_q = [[1.0, 1.0], [0.0, 1.0]]
    assert uniform_filter_run(0.5, src_q) == 6
    assert uniform_filter_run(0.75, src_q) == 0
    assert uniform_filter_run(0.75, [[0.0, 1.0], [0.0, 1.0]]) == 6  # both agree: mass 1


def test_tied_advised_values_score_their_first_best_action():
    w = FiniteWorld.from_outcomes([[[(1.0, 0, 1.0, False)], [(1.0, 0, 0.0, False)]]], [1.0])
    av = np.array([[1.0, 1.0]])
    arr = Arrays(av, np.zeros((1, 2)), av, np.array([0, 1]), 0)
    for optimal, good in (([True, False], 1), ([False, True], 0)):
        res = QLearner(w, config=LearnerConfig(max_steps=1)).learn(
            1, seed=0, transfer=TransferPolicy(arr), optimal=np.array([optimal]))
        assert res.advised[0] == 1 and res.advised_optimal[0] == good


def test_localisation_prior_of_one_or_no_tried_state():
    one = SourceModel.from_log([1], [0], [1], [-1.0], [2], 3, 1)
    np.testing.assert_array_equal(ident.localisation(one, np.zeros((3, 1))).prior, [0, 1, 0])
    none = SourceModel.from_log([], [], [], [], [], 2, 1)
    np.testing.assert_array_equal(ident.localisation(none, np.zeros((2, 1))).prior, [0, 0])


def test_abstract_model_numbers_loose_states_apart():
    """One concept {0} at level 1; states 1 and 2 are no concept's: abstract states 1 and 2.
    State 1 goes to state 0 (abstract 0), state 2 to state 1 (abstract 1)."""
    mod = SourceModel.from_log([1, 2], [0, 0], [0, 1], [-1.0, -2.0], [1, 1], 3, 1)
    abs_model, label = ident.abstract_model(hierarchy([[0]]), mod)
    np.testing.assert_array_equal(label, [0, 1, 2])
    np.testing.assert_array_equal(abs_model.off, [0, 0, 1, 2])
    np.testing.assert_array_equal(abs_model.next, [0, 1])


def test_oracle_state_checks_its_inputs():
    """oracle_state: a localisation only, and a source id in the model for every world state."""
    from fconcepts.identification import localisation, oracle_state

    model = SourceModel.from_log([0, 1], [0, 0], [1, -1], [-1.0, 0.0], [3, 2], 2, 1)
    loc = localisation(model, np.zeros((2, 1)))
    ok = oracle_state(loc, np.array([1, 0, 1]))
    assert ok.truth.tolist() == [1, 0, 1] and ok.mode == loc.mode and loc.truth is None
    assert oracle_state(loc, np.array([0])).truth.tolist() == [0]  # one world state is enough
    assert oracle_state(loc, np.array([1, 1])).truth.tolist() == [1, 1]  # not every id used
    for bad in (np.array([[0, 1]]), np.array([], np.int64), np.array([0, -1]),
                np.array([0, 2]), np.array([0, 3])):
        with pytest.raises(InputError, match="source_percept must map every world state"):
            oracle_state(loc, bad)
    for mode in (IDENT_NONE, IDENT_SIGNATURE):
        with pytest.raises(InputError, match="needs a localisation"):
            oracle_state(dataclasses.replace(loc, mode=mode), np.array([0, 1]))
