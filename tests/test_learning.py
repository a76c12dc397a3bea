"""The learner (SPEC 2) and the transfer schedule (SPEC 7) against closed forms and the
pure-Python reference in :mod:`fconcepts.reference`."""


import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts import reference
from fconcepts._kernels.evaluation import greedy_rollouts
from fconcepts.errors import InputError
from fconcepts.hierarchy import HierarchyArrays
from fconcepts.identification import SourceModel, localisation
from fconcepts.learning import (
    LearnerConfig,
    QLearner,
    learn,
    rng_state,
    sensor_bundle,
    world_bundle,
)
from fconcepts.transfer import TransferPolicy, TransferRun
from fconcepts.worlds import FiniteWorld

GAMMA = 0.9


def chain_world(S=5, goal_reward=10.0):
    """States 0..S-1, action 0 left, 1 right; right at S-1 ends with ``goal_reward``."""
    ns = np.zeros((S, 2), int)
    rw = np.full((S, 2), -1.0)
    te = np.zeros((S, 2), bool)
    for s in range(S):
        ns[s] = max(s - 1, 0), min(s + 1, S - 1)
    rw[S - 1, 1], te[S - 1, 1] = goal_reward, True
    return FiniteWorld.from_deterministic(ns, rw, te, np.full(S, 1 / S))


def chain_q_star(S=5, goal=10.0, g=GAMMA):
    """Closed form: Q*(s, right) = goal g^k - (1 - g^k)/(1 - g), k = S-1-s steps to go;
    Q*(s, left) = -1 + g Q*(max(s-1, 0), right)."""
    k = S - 1 - np.arange(S)
    right = goal * g**k - (1 - g**k) / (1 - g)
    left = -1 + g * right[np.maximum(np.arange(S) - 1, 0)]
    return np.stack([left, right], axis=1)


def random_world(seed, S=6, m=3, noise=0.2):
    rng = np.random.default_rng(seed)
    ns = rng.integers(0, S, (S, m))
    rw = rng.normal(size=(S, m)).round(2)
    te = rng.random((S, m)) < 0.15
    return FiniteWorld.from_deterministic(ns, rw, te, rng.dirichlet(np.ones(S)), noise=noise)


Arrays = HierarchyArrays  # the flat form the transfer kernel reads


def test_q_converges_to_closed_form_optimum():
    cfg = LearnerConfig(alpha=0.5, tau_decay=0.0, tau_min=50.0, max_steps=200)
    res = learn(chain_world(), 4000, config=cfg, seed=3)
    np.testing.assert_allclose(res.Q, chain_q_star(), atol=1e-9)
    np.testing.assert_allclose(chain_world().value_iteration(GAMMA), chain_q_star(), atol=1e-9)
    assert res.n_cut == 0


def one_state_world(rewards, probs, m=1):
    """A single state whose every action ends the episode with a random reward."""
    out = [[[(p, 0, r, True) for r, p in zip(rewards, probs, strict=True)]] * m]
    return FiniteWorld.from_outcomes(out, [1.0])


@pytest.mark.parametrize("K", [1.0, 2.5])
def test_welford_variance_and_eq5(K):
    world = one_state_world([0.0, 1.0, 5.0], [0.5, 0.3, 0.2])
    agent = QLearner(world, config=LearnerConfig(K=K, U0=777.0))
    first = agent.learn(1, seed=11)
    assert agent.U[0, 0] == 777.0  # U0 before two targets
    rest = agent.learn(199)
    targets = np.concatenate([first.returns, rest.returns])  # one step to terminal: y = r
    assert set(np.unique(targets)) <= {0.0, 1.0, 5.0} and len(np.unique(targets)) == 3
    var = np.var(targets, ddof=1)
    np.testing.assert_allclose(agent.variance()[0, 0], var, rtol=1e-12)
    np.testing.assert_allclose(agent.U[0, 0], var / (K * 200 + 1), rtol=1e-12)
    assert agent.C[0, 0] == 200


def test_unvisited_pairs_keep_u0_and_counts_are_visits():
    res = learn(chain_world(), 3, config=LearnerConfig(U0=123.0), seed=0)
    assert np.all(res.U[res.C < 2] == 123.0)
    assert res.C.sum() == res.lengths.sum()


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), wseed=st.integers(0, 1000),
       unit=st.sampled_from(["episode", "step"]))
def test_kernel_matches_reference_bit_for_bit(seed, wseed, unit):
    world = random_world(wseed)
    cfg = LearnerConfig(max_steps=30, tau_unit=unit, tau_decay=0.3, tau_min=0.5)
    agent = QLearner(world, config=cfg)
    res = agent.learn(8, seed=seed)
    shape = (world.n_states, world.n_actions)
    Q, U, C = np.zeros(shape), np.full(shape, cfg.U0), np.zeros(shape, np.int64)
    ref = reference.run_episodes(world, np.arange(world.n_states), Q, U, C, np.zeros(shape),
                                 np.zeros(shape), rng_state(seed), cfg, 8)
    np.testing.assert_array_equal(res.returns, ref[0])
    np.testing.assert_array_equal(res.lengths, ref[1])
    np.testing.assert_array_equal(res.cut, ref[2])
    np.testing.assert_array_equal(res.Q, Q)
    np.testing.assert_array_equal(res.U, U)
    np.testing.assert_array_equal(res.C, C)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), wseed=st.integers(0, 1000), goal=st.booleans())
def test_greedy_rollouts_match_reference_bit_for_bit(seed, wseed, goal):
    world = random_world(wseed)
    rng = np.random.default_rng(wseed)
    if goal:  # a success predicate: only the terminal outcomes of some outcomes succeed
        world = world.with_success(world.terminal & (rng.random(world.terminal.size) < 0.5))
    percept = rng.integers(0, 4, world.n_states)  # an aliasing sensor: 4 ids
    Q = rng.normal(size=(4, world.n_actions)).round(1)  # rounded: ties happen
    n, cap = 12, 25
    out = np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.bool_)
    greedy_rollouts(world_bundle(world), sensor_bundle(percept), Q, n, cap, rng_state(seed),
                    *out)
    ref = reference.greedy_rollouts(world, percept, Q, n, cap, rng_state(seed))
    for got, want in zip(out, ref, strict=True):
        np.testing.assert_array_equal(got, want)


def random_hierarchy(rng, m, sizes):
    n = sum(sizes)
    q = rng.normal(size=(n, m))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Arrays(q, rng.random((n, m)) * 0.2, q.copy(),
                  np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64), n - 1)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), wseed=st.integers(0, 1000))
def test_transfer_kernel_matches_reference_bit_for_bit(seed, wseed):
    world = random_world(wseed)
    arrays = random_hierarchy(np.random.default_rng(wseed), world.n_actions, [4, 2, 1])
    policy = TransferPolicy(arrays)
    cfg = LearnerConfig(max_steps=30)
    agent = QLearner(world, config=cfg, q_init=policy.initial_q())
    res = agent.learn(6, seed=seed, transfer=policy)
    shape = (world.n_states, world.n_actions)
    Q = np.tile(policy.initial_q(), (world.n_states, 1))
    U, C = np.full(shape, cfg.U0), np.zeros(shape, np.int64)
    ref = reference.run_episodes(world, np.arange(world.n_states), Q, U, C, np.zeros(shape),
                                 np.zeros(shape), rng_state(seed), cfg, 6, transfer=arrays)
    np.testing.assert_array_equal(res.returns, ref[0])
    np.testing.assert_array_equal(res.advised, ref[3])
    np.testing.assert_array_equal(res.Q, Q)
    assert res.advised.sum() > 0


def test_transfer_schedule_levels_h_minus_m_then_softmax():
    """One state, three self-looping actions with rewards 1, 10, 100. Level l's single concept
    advises action 3 - l almost surely (transfer tau 1e-3). Visits: M = 0 -> level 3 -> action 2;
    then M = 1 -> level 2 -> action 1 (twice, until C = [0, 2, 1]); then M = 2 -> level 1 ->
    action 0 (three times, until M = 3 = H). Six advised steps: C = [3, 2, 1], return 123."""
    world = FiniteWorld.from_outcomes(
        [[[(1.0, 0, r, False)] for r in (1.0, 10.0, 100.0)]], [1.0])
    av = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    arrays = Arrays(av, np.zeros((3, 3)), av, np.array([0, 1, 2, 3]), 2)
    policy = TransferPolicy(arrays, tau=1e-3)
    agent = QLearner(world, config=LearnerConfig(max_steps=6))
    res = agent.learn(1, seed=0, transfer=policy)
    np.testing.assert_array_equal(res.C, [[3, 2, 1]])
    assert res.returns[0] == 123.0 and res.advised[0] == 6 and res.cut[0]
    more = agent.learn(3, transfer=policy)  # M >= H now: the learner's own softmax only
    assert more.advised.sum() == 0 and more.lengths.sum() == 18


def test_flat_levels_use_level_one_only():
    world = FiniteWorld.from_outcomes(
        [[[(1.0, 0, r, False)] for r in (1.0, 10.0, 100.0)]], [1.0])
    av = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    arrays = Arrays(av, np.zeros((3, 3)), av, np.array([0, 1, 2, 3]), 2)
    agent = QLearner(world, config=LearnerConfig(max_steps=4))
    res = agent.learn(1, seed=0, transfer=TransferPolicy(arrays, tau=1e-3, levels="flat"))
    # first step: L = 0 -> top concept (action 2); then level 1 (action 0) until M = 3
    np.testing.assert_array_equal(res.C, [[3, 0, 1]])
    assert res.advised[0] == 4


@pytest.mark.parametrize("handover, q", [
    ("off", [0.1, 0.0, 0.0]),  # the paper: concepts only choose actions
    ("seed", [1.0, 0.5, 0.25]),  # Q(s) = the advised values
    ("untried", [0.1, 0.5, 0.25]),  # only the untried actions take them
    ("explore", [0.1, 0.1, 0.1]),  # untried actions raised to the best tried value
])
def test_handover_rewrites_q_when_the_advice_ends(handover, q):
    """One state, one level (H = 1) whose concept advises action 0 (values 1, 0.5, 0.25 at
    transfer tau 1e-3). Q starts at 0, so the first step is advised by the top concept;
    its update Q(0) = 0.9 * 0 + 0.1 * (1 + 0.9 * 0) = 0.1 makes M = H and the advice ends."""
    world = FiniteWorld.from_outcomes(
        [[[(1.0, 0, r, False)] for r in (1.0, 10.0, 100.0)]], [1.0])
    av = np.array([[1.0, 0.5, 0.25]])
    arrays = Arrays(av, np.zeros((1, 3)), av, np.array([0, 1]), 0)
    agent = QLearner(world, config=LearnerConfig(max_steps=1))
    res = agent.learn(1, seed=0, transfer=TransferPolicy(arrays, tau=1e-3, handover=handover))
    assert res.advised[0] == 1
    np.testing.assert_allclose(res.Q, [q], rtol=0, atol=1e-15)


def test_advise_visits_shortens_the_advice():
    """The schedule world of the test above with three levels, advising only while M < 1:
    one advised step (action 2, from the top concept), then the learner's own softmax."""
    world = FiniteWorld.from_outcomes(
        [[[(1.0, 0, r, False)] for r in (1.0, 10.0, 100.0)]], [1.0])
    av = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    arrays = Arrays(av, np.zeros((3, 3)), av, np.array([0, 1, 2, 3]), 2)
    agent = QLearner(world, config=LearnerConfig(max_steps=6))
    res = agent.learn(1, seed=0, transfer=TransferPolicy(arrays, tau=1e-3, advise_visits=1))
    assert res.advised[0] == 1 and res.C[0, 2] >= 1


def test_fading_advice_is_taken_with_probability_one_minus_m_over_n():
    """One state, two actions that end the episode with reward 0 (so Q stays 0 and the own
    softmax is uniform); both levels (H = 2) advise action 0. Without fade: M = 0 and M = 1 are
    advised, 2 advised steps in every run. With fade, M = 1 is advised with probability 1/2.
    From C = [1, 0]: advised 1/2 (then M = 2), own action 0 1/4 (M = 2), own action 1 1/4
    (C = [1, 1], still M = 1); from C = [1, 1]: advised 1/2, else any own action ends it. So
    P(2 advised steps) = 1/2 + 1/4 x 1/2 = 5/8, else 1: mean 13/8, sd 0.48."""
    world = FiniteWorld.from_outcomes([[[(1.0, 0, 0.0, True)], [(1.0, 0, 0.0, True)]]], [1.0])
    av = np.array([[1.0, 0.0], [1.0, 0.0]])
    arrays = Arrays(av, np.zeros((2, 2)), av, np.array([0, 1, 2]), 1)
    counts = {}
    for fade in (False, True):
        policy = TransferPolicy(arrays, tau=1e-3, fade=fade)
        counts[fade] = np.array([QLearner(world).learn(12, seed=k, transfer=policy).advised.sum()
                                 for k in range(3000)])
    assert np.all(counts[False] == 2)
    assert set(np.unique(counts[True])) == {1, 2}
    assert counts[True].mean() == pytest.approx(13 / 8, abs=0.035)  # 4 standard errors


@pytest.mark.parametrize("kwargs, match", [
    ({"handover": "sometimes"}, "handover must be one of"),
    ({"advise_visits": 0}, "advise_visits must be a positive integer"),
    ({"advise_visits": 4}, "only localisation can advise beyond"),
])
def test_transfer_policy_rejects_bad_options(kwargs, match):
    av = np.eye(3)
    arrays = Arrays(av, np.zeros((3, 3)), av, np.array([0, 1, 2, 3]), 2)
    with pytest.raises(InputError, match=match):
        TransferPolicy(arrays, **kwargs)


def localising_policy(world, **kw):
    """A localisation policy over a random three-level hierarchy, from a source that learnt
    ``world`` with its world states as ids."""
    source = learn(world, 60, seed=0, record_outcomes=True)
    model = SourceModel.from_outcome_counts(world, np.arange(world.n_states),
                                            source.outcome_counts)
    arrays = random_hierarchy(np.random.default_rng(1), world.n_actions, [4, 2, 1])
    return TransferPolicy(arrays, identification=localisation(model, source.Q), **kw)


def test_a_transfer_run_continues_over_learn_calls():
    """The identification state belongs to the run the policy starts: passing the run back
    continues it (one long run, bit for bit); passing the policy again starts a new one."""
    world = random_world(3)
    policy = localising_policy(world)
    one = QLearner(world, config=LearnerConfig(max_steps=30))
    whole = one.learn(20, seed=7, transfer=policy)
    two = QLearner(world, config=LearnerConfig(max_steps=30))
    first = two.learn(8, seed=7, transfer=policy)
    rest = two.learn(12, transfer=first.transfer_run)
    assert isinstance(first.transfer_run, TransferRun) and rest.transfer_run is first.transfer_run
    np.testing.assert_array_equal(np.concatenate([first.returns, rest.returns]), whole.returns)
    np.testing.assert_array_equal(np.concatenate([first.advised, rest.advised]), whole.advised)
    np.testing.assert_array_equal(two.Q, one.Q)
    for got, want in zip(rest.transfer_run.state, whole.transfer_run.state, strict=True):
        np.testing.assert_array_equal(got, want)
    assert rest.transfer_run.state.belief_tot.sum() > 0  # the filter did run
    fresh = two.learn(1, transfer=policy).transfer_run
    assert fresh is not first.transfer_run
    assert fresh.state.belief_tot.sum() < rest.transfer_run.state.belief_tot.sum()


def test_transfer_must_be_a_policy_or_its_run():
    world = random_world(3)
    with pytest.raises(InputError, match="transfer must be a fconcepts.transfer.TransferPolicy"):
        QLearner(world).learn(1, transfer=object())
    run = QLearner(world).learn(1, seed=0, transfer=localising_policy(world)).transfer_run
    other = chain_world(S=4)
    with pytest.raises(InputError, match="this transfer run belongs to"):
        QLearner(other).learn(1, seed=0, transfer=run)


def test_transfer_off_equals_plain_learner():
    world = random_world(5)
    a = learn(world, 20, seed=9)
    agent = QLearner(world)
    b = agent.learn(20, seed=9, transfer=None)
    np.testing.assert_array_equal(a.returns, b.returns)
    np.testing.assert_array_equal(a.Q, b.Q)


def test_seeds_reproduce_and_continue():
    world = random_world(2)
    a = learn(world, 10, seed=4)
    b = learn(world, 10, seed=4)
    c = learn(world, 10, seed=5)
    np.testing.assert_array_equal(a.returns, b.returns)
    assert not np.array_equal(a.returns, c.returns)
    agent = QLearner(world)
    first, second = agent.learn(4, seed=4), agent.learn(6)
    np.testing.assert_array_equal(np.concatenate([first.returns, second.returns]), a.returns)
    np.testing.assert_array_equal(agent.Q, a.Q)


def test_step_cap_cuts_and_counts():
    world = FiniteWorld.from_outcomes([[[(1.0, 0, -1.0, False)]] * 2], [1.0])
    res = learn(world, 5, config=LearnerConfig(max_steps=7), seed=1)
    np.testing.assert_array_equal(res.lengths, 7)
    assert res.n_cut == 5 and np.all(res.returns == -7)


def test_percept_aliasing_shares_rows():
    world = chain_world()
    percept = np.array([0, 0, 1, 1, 2])
    res = learn(world, 50, percept=percept, seed=2)
    assert res.Q.shape == (3, 2)
    assert res.C.sum() == res.lengths.sum()


@pytest.mark.parametrize("kwargs, field", [
    ({"alpha": 0.0}, "alpha"), ({"alpha": 1.5}, "alpha"), ({"gamma": -0.1}, "gamma"),
    ({"gamma": 1.1}, "gamma"), ({"tau_min": 0.0, "tau_scale": 0.0}, "tau"),
    ({"tau_min": -1.0}, "tau_min"), ({"U0": 0.0}, "U0"), ({"max_steps": 0}, "max_steps"),
    ({"tau_unit": "hour"}, "tau_unit"), ({"K": -1.0}, "K"),
])
def test_config_rejects_bad_values(kwargs, field):
    with pytest.raises(InputError, match=field):
        LearnerConfig(**kwargs)


def test_bad_percept_and_q_init():
    world = chain_world()
    with pytest.raises(InputError, match="percept"):
        QLearner(world, percept=np.zeros(3, int))
    with pytest.raises(InputError, match="q_init"):
        QLearner(world, q_init=np.zeros(5))
    with pytest.raises(InputError, match="n_episodes"):
        QLearner(world).learn(0)


def test_huge_rewards_raise_instead_of_nan():
    world = FiniteWorld.from_outcomes([[[(1.0, 0, 1e308, False)]]], [1.0])
    with pytest.raises(FloatingPointError, match="NaN or infinite"):
        learn(world, 1, config=LearnerConfig(alpha=1.0, gamma=1.0, max_steps=50), seed=0)


def test_temperature_schedule_is_the_papers():
    cfg = LearnerConfig()
    np.testing.assert_allclose(cfg.temperature([0, 1, 5]), np.exp(-np.array([0, 1, 5])) + 1)
