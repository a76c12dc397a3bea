"""The exploration-only controls (issue 13): ``optimistic`` (Q initialised to the world's value
bound) and ``count-bonus`` (a visit-count bonus in the learner's own softmax), hand-worked on
tiny worlds, against the paper's learner and the pure-Python reference, and through the
command line. (The bit-for-bit comparison of both conditions with the reference in the case
studies is ``tests/test_reference_identification.py``, which runs every condition.)"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts import reference
from fconcepts.cli import main
from fconcepts.conditions import (
    CONDITIONS,
    CONTROLS,
    count_bonus_beta,
    group,
    reward_magnitude,
    value_bound,
)
from fconcepts.conditions_base import CaseContext, ConditionParams
from fconcepts.errors import InputError
from fconcepts.experiments import ProtocolConfig, make_case, run_one, seeds
from fconcepts.learning import LearnerConfig, QLearner, rng_state
from fconcepts.worlds import FiniteWorld


def two_state_world() -> FiniteWorld:
    """State 0: action 0 goes on to state 1 (-1), action 1 ends the episode (+5; its second
    outcome, +1000, has probability 0 and never happens). State 1: action 0 goes on (+2 to
    state 0 or -3 staying, half each), action 1 ends (0). So a = 2 (the largest reward of an
    outcome that goes on) and b = 5 (of one that ends the episode)."""
    return FiniteWorld.from_outcomes([
        [[(1.0, 1, -1.0, False)], [(1.0, 0, 5.0, True), (0.0, 0, 1000.0, False)]],
        [[(0.5, 0, 2.0, False), (0.5, 1, -3.0, False)], [(1.0, 1, 0.0, True)]],
    ], [1.0, 0.0])


def random_world(seed, S=6, m=3, noise=0.2) -> FiniteWorld:
    rng = np.random.default_rng(seed)
    ns = rng.integers(0, S, (S, m))
    rw = rng.normal(size=(S, m)).round(2)
    te = rng.random((S, m)) < 0.15
    return FiniteWorld.from_deterministic(ns, rw, te, rng.dirichlet(np.ones(S)), noise=noise)


def bare_context(world: FiniteWorld, gamma: float | None = 0.9,
                 params: ConditionParams | None = None) -> CaseContext:
    """A context with nothing of the source (no hierarchy, no tables, no mapping): the
    exploration-only controls must not need any of it."""
    return CaseContext(world, None, None, None, None, np.arange(world.n_states),
                       params=params or ConditionParams(), gamma=gamma)


# -- the value bound (optimistic) ---------------------------------------------------------------

@pytest.mark.parametrize("gamma, bound", [(0.9, 20.0), (0.5, 5.0), (0.0, 5.0)])
def test_value_bound_hand_worked(gamma, bound):
    """max(b, a / (1 - gamma)) with a = 2, b = 5: going on for ever at 2 a step (20 at 0.9),
    or ending at once with 5 (at 0.5: 2 / 0.5 = 4 < 5; at 0: 2 < 5)."""
    assert value_bound(two_state_world(), gamma) == pytest.approx(bound, rel=1e-12)


def test_the_bound_of_a_losing_world_is_its_best_exit():
    """Every reward < 0: going on (-1 a step) or ending (-4). The bound is -4 at gamma 0.9
    (going on for ever costs -10) and -2 at 0.5; both equal max Q*, and gamma = 1 gives -4."""
    world = FiniteWorld.from_outcomes([[[(1.0, 0, -1.0, False)], [(1.0, 0, -4.0, True)]]],
                                      [1.0])
    for gamma, bound in ((0.9, -4.0), (0.5, -2.0)):
        assert value_bound(world, gamma) == pytest.approx(bound, rel=1e-12)
        assert world.value_iteration(gamma).max() == pytest.approx(bound, rel=1e-9)
    assert value_bound(world, 1.0) == -4.0


def test_gamma_one_gives_a_bound_or_a_clear_error():
    assert value_bound(FiniteWorld.from_outcomes(
        [[[(1.0, 0, 0.0, False)], [(1.0, 0, -1.0, True)]]], [1.0]), 1.0) == 0.0
    with pytest.raises(InputError, match="collected forever.*gamma < 1"):
        value_bound(two_state_world(), 1.0)
    endless = FiniteWorld.from_outcomes([[[(1.0, 0, -1.0, False)]]], [1.0])
    assert value_bound(endless, 0.9) == pytest.approx(-10.0)
    with pytest.raises(InputError, match="no outcome ends an episode"):
        value_bound(endless, 1.0)
    with pytest.raises(InputError, match="gamma must lie in"):
        value_bound(endless, 1.5)


@settings(max_examples=40, deadline=None)
@given(wseed=st.integers(0, 10_000), gamma=st.floats(0.0, 0.99), perm_seed=st.integers(0, 99))
def test_the_bound_bounds_q_star_and_r_max(wseed, gamma, perm_seed):
    """Above every optimal value, never above r_max / (1 - gamma) (r_max > 0) or r_max
    (r_max <= 0), and the same however the world's states are numbered."""
    world = random_world(wseed)
    bound = value_bound(world, gamma)
    assert bound >= world.value_iteration(gamma).max() - 1e-9
    r_max = float(world.reward[world.prob > 0].max())
    assert bound <= (r_max / (1 - gamma) if r_max > 0 else r_max) + 1e-12
    perm = np.random.default_rng(perm_seed).permutation(world.n_states)
    assert value_bound(world.relabelled(perm), gamma) == bound


def test_the_paper_worlds_bounds_and_betas():
    """Grid world: +100 ends the episode, -1 and -10 otherwise: bound 100 (not 100 / 0.1).
    Taxi: its +100 pickup goes on: 100 / (1 - 0.9). Both: beta = max |r| = 100."""
    for case, bound in (("gridworld", 100.0), ("taxi", 100.0 / (1 - 0.9))):
        world, _ = make_case(ProtocolConfig(case=case))
        assert value_bound(world, 0.9) == bound
        assert reward_magnitude(world) == 100.0 == count_bonus_beta(world)


def test_optimistic_starts_every_pair_at_the_bound():
    world = two_state_world()
    setup = CONDITIONS["optimistic"].setup(bare_context(world), None)
    assert setup.transfer is None and setup.reuse is None and setup.count_bonus == 0.0
    agent = QLearner(world, config=LearnerConfig(), q_init=setup.q_init)
    np.testing.assert_array_equal(agent.Q, np.full((2, 2), 2.0 / (1.0 - 0.9)))
    assert agent.Q[0, 0] == pytest.approx(20.0, rel=1e-12)
    np.testing.assert_array_equal(
        CONDITIONS["optimistic"].setup(bare_context(world, gamma=0.5), None).q_init, [5.0, 5.0])
    with pytest.raises(InputError, match="gamma"):
        CONDITIONS["optimistic"].setup(bare_context(world, gamma=None), None)


# -- the count bonus ----------------------------------------------------------------------------

def test_beta_is_the_rule_or_the_given_value_and_is_checked():
    world = two_state_world()
    assert reward_magnitude(world) == 5.0  # |-1|, 5, 2, |-3|, 0; the impossible 1000 not
    assert CONDITIONS["count-bonus"].setup(bare_context(world), None).count_bonus == 5.0
    given_beta = bare_context(world, params=ConditionParams(count_bonus_beta=0.25))
    setup = CONDITIONS["count-bonus"].setup(given_beta, None)
    assert setup.count_bonus == 0.25 and setup.q_init is None and setup.transfer is None
    for bad in (-1.0, math.nan, math.inf, "2", True):
        with pytest.raises(InputError, match="count_bonus_beta must be a finite number >= 0"):
            ConditionParams(count_bonus_beta=bad)
    with pytest.raises(InputError, match="count_bonus must be a finite number >= 0"):
        QLearner(world).learn(1, seed=0, count_bonus=-0.5)


ONE_STATE = FiniteWorld.from_outcomes([[[(1.0, 0, 0.0, False)], [(1.0, 0, 0.0, False)]]],
                                      [1.0])


def first_action(beta: float, seed: int) -> int:
    """The action the learner takes in one step from Q = (1, 2) and counts C = (0, 3), at the
    first episode's temperature 2."""
    agent = QLearner(ONE_STATE, config=LearnerConfig(max_steps=1), q_init=np.array([1.0, 2.0]))
    agent.C[0] = [0, 3]
    res = agent.learn(1, seed=seed, count_bonus=beta)
    return int(np.flatnonzero(res.C[0] - [0, 3])[0])


# beta: P(action 0). Values Q + beta / sqrt(C + 1) = (1 + beta, 2 + beta / 2): beta 2 gives
# (3, 3), so 1/2; beta 1 gives (2, 2.5), so 1 / (1 + e^(0.5 / 2)); beta 0 is the paper's
# (1, 2), 1 / (1 + e^(1 / 2)).
HAND_WORKED = {2.0: 0.5, 1.0: 0.43782349911420193, 0.0: 0.37754066879814546}


def test_bonus_values_and_probabilities_hand_worked():
    assert reference.bonus_values([1.0, 2.0], [0, 3], 2.0) == [3.0, 3.0]
    assert reference.bonus_values([1.0, 2.0], [0, 3], 1.0) == [2.0, 2.5]
    for beta, p0 in HAND_WORKED.items():
        v = [1.0 + beta, 2.0 + beta / 2]
        assert 1 / (1 + math.exp((v[1] - v[0]) / 2)) == pytest.approx(p0, rel=1e-14)
    # the kernel's choice, draw by draw: the start state takes the stream's first uniform, the
    # softmax its second, u; action 0 exactly when u < P(action 0)
    moved = 0
    for seed in range(300):
        rng = reference.Xoshiro256(rng_state(seed))
        rng.uniform()
        u = rng.uniform()
        for beta, p0 in HAND_WORKED.items():
            assert first_action(beta, seed) == (0 if u < p0 else 1), (seed, beta, u)
        moved += HAND_WORKED[0.0] <= u < HAND_WORKED[2.0]
    assert moved > 20  # draws where the bonus changed the choice


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), wseed=st.integers(0, 1000),
       beta=st.one_of(st.just(0.0), st.floats(5e-324, 1e-250)))
def test_a_vanishing_bonus_is_the_papers_learner_bit_for_bit(seed, wseed, beta):
    """beta -> 0: the bonus branch (beta > 0) gives the paper's learner's numbers exactly, with
    the same draws (returns, lengths, tables, the random stream's state)."""
    world = random_world(wseed)
    cfg = LearnerConfig(max_steps=30, tau_decay=0.3, tau_min=0.5)
    paper, bonus = QLearner(world, config=cfg), QLearner(world, config=cfg)
    a = paper.learn(8, seed=seed)
    b = bonus.learn(8, seed=seed, count_bonus=beta)
    for f in ("returns", "lengths", "cut", "Q", "U", "C"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    np.testing.assert_array_equal(paper._m2, bonus._m2)
    np.testing.assert_array_equal(paper._rng, bonus._rng)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), wseed=st.integers(0, 1000),
       beta=st.floats(0.01, 50.0), unit=st.sampled_from(["episode", "step"]))
def test_bonus_kernel_matches_reference_bit_for_bit(seed, wseed, beta, unit):
    world = random_world(wseed)
    cfg = LearnerConfig(max_steps=30, tau_unit=unit, tau_decay=0.3, tau_min=0.5)
    agent = QLearner(world, config=cfg)
    res = agent.learn(8, seed=seed, count_bonus=beta)
    shape = (world.n_states, world.n_actions)
    Q, U, C = np.zeros(shape), np.full(shape, cfg.U0), np.zeros(shape, np.int64)
    mean, m2 = np.zeros(shape), np.zeros(shape)
    ref = reference.run_episodes(world, np.arange(world.n_states), Q, U, C, mean, m2,
                                 rng_state(seed), cfg, 8, count_bonus=beta)
    for got, want in zip((res.returns, res.lengths, res.cut, res.Q, res.U, res.C, agent._m2),
                         (*ref[:3], Q, U, C, m2), strict=True):
        np.testing.assert_array_equal(got, want)


def test_the_bonus_only_chooses_the_updates_are_the_papers(monkeypatch):
    """Learning with the bonus from the transitions it chose: replaying that fixed sequence of
    (s, a, r, s', done) through the paper's update alone (no bonus anywhere) gives the kernel's
    tables bit for bit; and the bonus did choose other actions than the paper's learner."""
    world = random_world(3)
    cfg = LearnerConfig(max_steps=30)
    shape = (world.n_states, world.n_actions)
    log = []
    update = reference.q_update

    def logged(Q, U, C, mean, m2, s, a, r, done, s2, cfg):
        log.append((s, a, r, done, s2))
        return update(Q, U, C, mean, m2, s, a, r, done, s2, cfg)

    monkeypatch.setattr(reference, "q_update", logged)
    tables = np.zeros(shape), np.full(shape, cfg.U0), np.zeros(shape, np.int64)
    reference.run_episodes(world, np.arange(world.n_states), *tables, np.zeros(shape),
                           np.zeros(shape), rng_state(5), cfg, 10, count_bonus=3.0)
    agent = QLearner(world, config=cfg)
    res = agent.learn(10, seed=5, count_bonus=3.0)
    Q, U, C, mean, m2 = (np.zeros(shape), np.full(shape, cfg.U0), np.zeros(shape, np.int64),
                         np.zeros(shape), np.zeros(shape))
    for s, a, r, done, s2 in log:
        update(Q, U, C, mean, m2, s, a, r, done, s2, cfg)
    assert len(log) == res.lengths.sum()
    for got, want in ((agent.Q, Q), (agent.U, U), (agent.C, C), (agent._mean, mean),
                      (agent._m2, m2)):
        np.testing.assert_array_equal(got, want)
    paper = QLearner(world, config=cfg).learn(10, seed=5)
    assert not np.array_equal(paper.C, res.C)


def test_the_bonus_tries_every_action_first():
    """One state, three actions ending the episode with rewards 0, 0 and 1, a nearly greedy
    softmax (tau 0.01): once action 2 has been tried the paper's learner keeps to it, leaving
    an action untried; with the world's beta (1), an untried action's bonus (1) outranks a
    tried one's (0.71 plus Q <= 0.1) by e^29, so the first three visits try each action once."""
    world = FiniteWorld.from_outcomes([[[(1.0, 0, r, True)] for r in (0.0, 0.0, 1.0)]], [1.0])
    cfg = LearnerConfig(tau_scale=0.0, tau_min=0.01)
    beta = count_bonus_beta(world)
    assert beta == 1.0
    untried = 0
    for seed in range(20):
        bonus = QLearner(world, config=cfg)
        np.testing.assert_array_equal(bonus.learn(3, seed=seed, count_bonus=beta).C[0],
                                      [1, 1, 1])
        untried += (QLearner(world, config=cfg).learn(30, seed=seed).C[0] == 0).any()
    assert untried >= 5


# -- the conditions in the runner and on the command line --------------------------------------

def test_both_are_controls_and_mapping_free():
    for name in ("optimistic", "count-bonus"):
        assert name in CONTROLS and not CONDITIONS[name].uses_mapping
        assert group(name) == "control"


def test_runs_are_paired_with_none():
    """Run k of every condition draws from run k's seed: from Q = 0 (none), Q = bound
    (optimistic) or Q = 0 with equal bonuses (count-bonus) the first step's softmax is uniform,
    so a one-step episode is the same in all three, run by run; the second episode is not."""
    cfg = ProtocolConfig(case="gridworld", runs=6, episodes=1, source_episodes=20)
    world, perceptions = make_case(cfg)
    ctx = CaseContext(world, None, None, None, None, perceptions["target"].percept, gamma=0.9)
    first = cfg.with_(learner=LearnerConfig(max_steps=1), greedy_episodes=1)
    names = ("none", "optimistic", "count-bonus")
    for seed in seeds(cfg)[1]:
        out = run_one(first, ctx, seed, conditions=names)
        returns = [out[f"{c}/returns"] for c in names]
        np.testing.assert_array_equal(returns[0], returns[1])
        np.testing.assert_array_equal(returns[0], returns[2])
    two = cfg.with_(episodes=3)
    out = [run_one(two, ctx, seed, conditions=names) for seed in seeds(cfg)[1]]
    for c in names[1:]:
        assert any(not np.array_equal(o["none/returns"], o[f"{c}/returns"]) for o in out), c


def test_compare_runs_both_reproducibly_on_one_or_two_jobs(tmp_path):
    folders = []
    for jobs in ("1", "2"):
        out = tmp_path / f"jobs{jobs}"
        assert main(["compare", "gridworld", "--runs", "3", "--episodes", "20", "--conditions",
                     "none,optimistic,count-bonus", "--jobs", jobs, "--no-figures",
                     "--out", str(out)]) == 0
        folders.append(np.load(out / "gridworld" / "results.npz"))
    a, b = folders
    keys = [k for k in a.files if k != "config_json"]
    assert {k.split("_")[0] for k in keys} >= {"none", "optimistic", "count-bonus"}
    for k in keys:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    for c in ("optimistic", "count-bonus"):
        assert a[f"{c}_returns"].shape == (3, 20)
        assert not np.array_equal(a[f"{c}_returns"], a["none_returns"]), c
        assert a[f"{c}_advised"].sum() == 0
    metrics = (tmp_path / "jobs1" / "gridworld" / "metrics.csv").read_text()
    assert "gridworld,optimistic,jumpstart," in metrics
    assert "gridworld,count-bonus,jumpstart," in metrics
