"""Mapping-free identification (issue 7): the source's published model, the localisation
filter and the reward signature against hand-computed values, determinism of the new
conditions, and that none of them can read the world state or the true mapping."""

import numpy as np
import pytest

from fconcepts._kernels import bundles as kb
from fconcepts._kernels.identification import (
    belief_confidence,
    belief_sample,
    filter_start,
    filter_step,
    signature_concept,
)
from fconcepts.conditions import CONDITIONS
from fconcepts.conditions_base import CaseContext
from fconcepts.experiments import ProtocolConfig, case_context, make_case, seeds, train_source
from fconcepts.identification import (
    SourceModel,
    abstract_model,
    concept_norms,
    localisation,
    model_matching,
)
from fconcepts.learning import QLearner

NEW = ("scaled-advice", "scaled-handover", "reward-signature", "localisation",
       "localisation-handover", "localisation-explore", "localisation-short", "model-matching",
       "posterior-sampling")


@pytest.fixture(scope="module")
def grid():
    cfg = ProtocolConfig(case="gridworld", runs=2, episodes=15, source_episodes=300)
    world, perceptions = make_case(cfg)
    source = train_source(cfg, world, perceptions)
    return cfg, case_context(cfg, world, perceptions, source), seeds(cfg)[1]


def ident_inputs(n_actions, **fields):
    """The kernel's identification bundle with ``fields`` set (everything else off)."""
    return kb.no_identification(n_actions)._replace(**fields)


def localise_inputs(model, prior, c0=1.0, kappa=1.0, eps=0.1):
    """The localisation fields of the kernel's identification bundle."""
    return ident_inputs(model.n_actions, prior=prior, c0=c0, kappa=kappa, eps=eps,
                        mod_off=model.off, mod_p=model.p, mod_next=model.next, mod_r=model.r)


def ident_state(rsum=None, rsq=None, belief=None, belief_tot=None):
    """The kernel's identification state with the given arrays (the others empty)."""
    e = np.zeros((0, 0))
    return kb.IdentState(e if rsum is None else rsum, e if rsq is None else rsq,
                         e if belief is None else belief,
                         np.zeros(0) if belief_tot is None else belief_tot)


def two_state_model():
    """Source states x0, x1 and one action: x0 -> x0 with r = -1, x1 -> x1 with r = +1."""
    return SourceModel.from_log([0, 1], [0, 0], [0, 1], [-1.0, 1.0], [3, 2], 2, 1)


def test_source_model_merges_and_normalises_the_log():
    model = SourceModel.from_log([0, 0, 0, 1], [1, 1, 1, 0], [1, 1, -1, 0],
                                 [-1.0, -1.0, 5.0, 2.0], [1, 2, 1, 4], 2, 2)
    np.testing.assert_array_equal(model.off, [0, 0, 2, 3, 3])  # (0,0) untried, (0,1) 2 kinds
    np.testing.assert_allclose(model.p, [0.25, 0.75, 1.0])  # -1 end... sorted by (x', r)
    np.testing.assert_array_equal(model.next, [-1, 1, 0])
    np.testing.assert_array_equal(model.visits, [[0, 4], [4, 0]])
    mu, var = model.mean_reward()
    assert np.isnan(mu[0, 0]) and mu[0, 1] == pytest.approx(0.25 * 5 - 0.75)
    assert var[1, 0] == 0.0


def test_source_model_from_learning_counts_every_step(grid):
    cfg, ctx, _ = grid
    agent = QLearner(ctx.world, ctx.source_percept, cfg.learner)
    res = agent.learn(20, seed=1, record_outcomes=True)
    assert res.outcome_counts.sum() == res.lengths.sum()
    model = SourceModel.from_outcome_counts(ctx.world, ctx.source_percept, res.outcome_counts)
    assert model.visits.sum() == res.lengths.sum()
    np.testing.assert_array_equal(model.visits, res.C)  # the source's own visit counts
    rows = np.diff(model.off) > 0
    np.testing.assert_allclose(np.add.reduceat(model.p, model.off[:-1][rows]), 1.0)


def test_filter_update_matches_the_hand_computed_posterior():
    model = two_state_model()
    prior = np.array([0.5, 0.5])
    counts = np.zeros((2, 2))
    counts[0] = [0.0, 2.0]  # target id 0 was filtered twice as x1 before
    tot = np.zeros(2)
    filt, pred = np.empty(2), np.empty(2)
    ident, state = localise_inputs(model, prior), ident_state(belief=counts, belief_tot=tot)
    filter_start(1, ident, state, filt)  # fresh id 1: no evidence
    np.testing.assert_allclose(filt, prior)
    np.testing.assert_allclose(counts[1], prior)
    # step: a = 0, r = -1 (only x0 explains it), next id 0
    filter_step(filt, 0, -1.0, 0, 1, ident, state, pred)
    # prediction (1 - eps) [1, 0] + eps prior = [0.95, 0.05]; emission of id 0:
    # E = 1 + counts / (c0 prior) = [1, 5]; posterior [0.95, 0.25] / 1.2
    np.testing.assert_allclose(filt, [0.95 / 1.2, 0.25 / 1.2], rtol=1e-12)
    np.testing.assert_allclose(counts[0], [0.95 / 1.2, 2.0 + 0.25 / 1.2], rtol=1e-12)
    np.testing.assert_array_equal(tot, [1.0, 1.0])


def random_model(rng, X=7, m=3, rewards=(-1.0, 0.0, 2.0)):
    """A random source model: 1-3 outcomes per pair over ``rewards``, some of them final."""
    rows = [(x, a) for x in range(X) for a in range(m) for _ in range(rng.integers(1, 4))]
    x, a = np.array(rows).T
    x2 = np.where(rng.random(x.size) < 0.1, -1, rng.integers(0, X, x.size))
    r = rng.choice(rewards, x.size)
    return SourceModel.from_log(x, a, x2, r, rng.integers(1, 5, x.size), X, m)


@pytest.mark.parametrize("rewards", [(-1.0, 0.0, 2.0), (-1.0, -1.0 + 1e-12, 2.0)])
def test_filter_by_reward_class_equals_the_generic_loop_bit_for_bit(rewards):
    """The filter's fast path (the model split by reward) adds the same terms in the same
    order as the loop over every outcome; with two rewards within the tolerance of each other
    the filter takes the generic loop, and the two bundles agree too."""
    rng = np.random.default_rng(3)
    model = random_model(rng, rewards=rewards)
    loc = localisation(model, rng.normal(size=(model.n_states, model.n_actions)))
    fast = loc.kernel_bundle(model.n_actions)
    assert fast.rew.size == len(set(rewards)) and fast.cls_off[-1] == np.sum(model.next >= 0)
    generic = fast._replace(rew=np.zeros(0))
    n_ids, X = 4, model.n_states
    states = [loc.start_state(n_ids, model.n_actions) for _ in range(2)]
    filts, preds = [np.empty(X), np.empty(X)], [np.empty(X), np.empty(X)]
    for ident, state, filt in zip((fast, generic), states, filts, strict=True):
        filter_start(0, ident, state, filt)
    for _ in range(300):
        a, r, s2 = rng.integers(0, 3), rng.choice((*rewards, 5.0)), rng.integers(0, n_ids)
        for ident, state, filt, pred in zip((fast, generic), states, filts, preds, strict=True):
            filter_step(filt, a, r, s2, model.n_actions, ident, state, pred)
        np.testing.assert_array_equal(filts[0], filts[1])
    np.testing.assert_array_equal(states[0].belief, states[1].belief)


def test_filter_falls_back_to_the_prior_when_no_source_state_explains_the_reward():
    model = two_state_model()
    prior = np.array([0.5, 0.5])
    counts, tot = np.zeros((1, 2)), np.zeros(1)
    filt = np.array([1.0, 0.0])
    filter_step(filt, 0, 7.0, 0, 1, localise_inputs(model, prior),
                ident_state(belief=counts, belief_tot=tot), np.empty(2))
    np.testing.assert_allclose(filt, prior)


@pytest.mark.parametrize("u, x", [(0.0, 0), (0.19, 0), (0.2, 1), (0.69, 1), (0.7, 3),
                                  (0.999, 3)])
def test_posterior_sampling_draws_by_the_cumulative_posterior(u, x):
    b = np.array([0.2, 0.5, 0.0, 0.3])  # x = 2 has no mass and is never drawn
    src_q = np.arange(8.0).reshape(4, 2)
    out = np.empty(2)
    belief_sample(b, src_q, out, u)
    np.testing.assert_array_equal(out, src_q[x])


def test_gate_confidence_is_the_largest_mass_on_one_greedy_action():
    b = np.array([0.2, 0.5, 0.0, 0.3])
    src_best = np.array([1, 0, 1, 1])  # x = 0, 2, 3 prefer action 1; x = 1 action 0
    assert belief_confidence(b, src_best, np.empty(3)) == pytest.approx(0.5)
    assert belief_confidence(b, np.array([2, 2, 0, 2]), np.empty(3)) == pytest.approx(1.0)


def test_posterior_sampling_never_draws_a_state_without_mass():
    b = np.array([0.3, 0.3, 0.0])  # sums below u: rounding must not pick x = 2
    out = np.empty(1)
    belief_sample(b, np.array([[1.0], [2.0], [3.0]]), out, 0.9)
    assert out[0] == 2.0


def test_signature_picks_the_concept_whose_rewards_match():
    C = np.array([[2, 0]])
    rsum, rsq = np.array([[-20.0, 0.0]]), np.array([[200.0, 0.0]])  # two rewards of -10
    mean = np.array([[-1.0, -1.0], [-10.0, -1.0], [-10.0, 50.0]])
    var = np.zeros((3, 2))
    logprior = np.log([1.0, 1.0, 3.0])
    ident = ident_inputs(2, sig_mean=mean, sig_var=var, sig_logprior=logprior, noise_var=1.0)
    state = ident_state(rsum=rsum, rsq=rsq)
    assert signature_concept(0, C, state, 0, 2, ident) == 1
    # concepts 1 and 2 agree on the tried action: the prior (states covered) decides
    assert signature_concept(0, C, state, 0, 3, ident) == 2


class _Concepts:
    """A hierarchy stand-in: one level of concepts covering the given source states."""

    def __init__(self, *groups):
        from types import SimpleNamespace
        self.levels = [SimpleNamespace(concepts=[SimpleNamespace(states=np.array(g))
                                                 for g in groups])]
        self.n_levels = 1


def test_abstract_model_pools_the_concepts_outcomes():
    """Source: 0 -> 1 (r -1, 3 times), 1 -> 2 (r -1, once), 2 -> end (r 10, twice); state 3
    never acted. Concepts {0, 1} and {2}: concept 0 goes to itself 3/4 and to concept 1 1/4;
    concept 1 ends with 10; state 3 is an abstract state of its own (index 2)."""
    model = SourceModel.from_log([0, 1, 2], [0, 0, 0], [1, 2, -1], [-1.0, -1.0, 10.0],
                                 [3, 1, 2], 4, 1)
    abs_model, label = abstract_model(_Concepts([0, 1], [2]), model)
    np.testing.assert_array_equal(label, [0, 0, 1, 2])
    np.testing.assert_array_equal(abs_model.off, [0, 2, 3, 3])
    np.testing.assert_allclose(abs_model.p, [0.75, 0.25, 1.0])
    np.testing.assert_array_equal(abs_model.next, [0, 1, -1])
    np.testing.assert_array_equal(abs_model.visits, [[4], [2], [0]])
    Q = np.array([[1.0], [3.0], [10.0], [7.0]])
    mm = model_matching(_Concepts([0, 1], [2]), model, Q)
    np.testing.assert_allclose(mm.src_q, [[2.0], [10.0], [7.0]])  # mean Q of the members
    np.testing.assert_allclose(mm.prior, [2 / 3, 1 / 3, 0.0])  # states covered, if tried


def test_concept_norms_are_mean_source_norms(grid):
    _, ctx, _ = grid
    L = concept_norms(ctx.hierarchy, ctx.source_Q)
    c = ctx.hierarchy.levels[0].concepts[0]
    assert L[0] == pytest.approx(np.linalg.norm(ctx.source_Q[c.states], axis=1).mean())


@pytest.mark.parametrize("name", NEW)
def test_new_conditions_are_deterministic_under_their_seed(grid, name):
    cfg, ctx, run_seeds = grid
    out = []
    for _ in range(2):
        setup = CONDITIONS[name].setup(ctx, run_seeds[0])
        agent = QLearner(ctx.world, ctx.target_percept, cfg.learner, q_init=setup.q_init)
        res = agent.learn(cfg.episodes, seed=run_seeds[0], transfer=setup.transfer)
        out.append(res)
        assert res.advised.sum() > 0
    np.testing.assert_array_equal(out[0].returns, out[1].returns)
    np.testing.assert_array_equal(out[0].Q, out[1].Q)


class _RewardsOnly:
    """A world's outcome rewards (their probabilities, whether they end the episode) and its
    action count: what the exploration-only controls read; no dynamics, start or states."""

    def __init__(self, world):
        for name in ("n_actions", "prob", "reward", "terminal", "name"):
            setattr(self, name, getattr(world, name))

    def __getattr__(self, name):
        raise AssertionError(f"a mapping-free condition read ctx.world.{name}")


class _SourceOnly:
    """The case context without anything indexed by world states or giving the mapping."""

    policy = CaseContext.policy

    def __init__(self, ctx):
        for name in ("hierarchy", "source_Q", "source_U", "source_model", "transfer_tau",
                     "params", "gamma"):  # params, gamma: scalars only
            setattr(self, name, getattr(ctx, name))
        self.world = _RewardsOnly(ctx.world)

    def __getattr__(self, name):
        raise AssertionError(f"a mapping-free condition read ctx.{name}")


def test_mapping_free_conditions_only_read_the_sources_own_knowledge(grid):
    cfg, ctx, run_seeds = grid
    n_abstract = abstract_model(ctx.hierarchy, ctx.source_model)[0].n_states
    for cond in CONDITIONS.values():
        if cond.uses_mapping:
            continue
        setup = cond.setup(_SourceOnly(ctx), run_seeds[0])  # raises if it reads the world
        assert setup.reuse is None
        if setup.transfer is None:
            continue  # no advice, no identification
        advice, ident, _ = setup.transfer.start_run(ctx.world, ctx.n_target_ids).bundles()
        assert advice.query_q.size == 0 and advice.query_u.size == 0, cond.name
        if ident.mode:
            # rows: the source's own ids (its model's), or model-matching's abstract states
            n_x = ident.prior.size
            assert n_x in (0, ctx.source_model.n_states, n_abstract), cond.name
            assert ident.src_q.shape[0] == n_x
            assert ident.mod_off.size in (1, n_x * ctx.world.n_actions + 1)
    assert all(not CONDITIONS[n].uses_mapping for n in NEW)


def test_gate_advises_only_a_confident_filter(grid):
    """gate = 0 advises every visit M < H; a gate lets the learner's own softmax choose while
    the filter is not that confident of one greedy action; gate = 1 almost never advises."""
    cfg, ctx, run_seeds = grid
    advised = []
    for gate in (0.0, 0.9, 1.0):
        loc = localisation(ctx.source_model, ctx.source_Q, gate=gate)
        policy = ctx.policy(identification=loc)
        agent = QLearner(ctx.world, ctx.target_percept, cfg.learner, q_init=policy.initial_q())
        advised.append(agent.learn(cfg.episodes, seed=run_seeds[0], transfer=policy)
                       .advised.sum())
    assert advised[0] > advised[1] > advised[2]


def test_localisation_needs_the_model_and_checks_parameters(grid):
    _, ctx, _ = grid
    with pytest.raises(Exception, match="eps"):
        localisation(ctx.source_model, ctx.source_Q, eps=0.0)
    with pytest.raises(Exception, match="gate must lie in"):
        localisation(ctx.source_model, ctx.source_Q, gate=1.5)
    bare = CaseContext(ctx.world, ctx.hierarchy, ctx.source_Q, ctx.source_U,
                       ctx.source_percept, ctx.target_percept)
    with pytest.raises(Exception, match="empirical model"):
        CONDITIONS["localisation"].setup(bare, None)


def test_a_source_state_reached_but_never_tried_keeps_the_filter_running():
    """The source went 0 -> 1 and its episode was cut there: state 1 has no prior mass but the
    model predicts it. The target's filter then gives it mass; the emission of an id with soft
    counts of state 1 must not divide by c0 x 0 (it did, docs/mutation.md: with numba's JIT a
    ZeroDivisionError): a state outside the prior's support gives no evidence."""
    from fconcepts.hierarchy import HierarchyArrays
    from fconcepts.learning import LearnerConfig
    from fconcepts.transfer import TransferPolicy
    from fconcepts.worlds import FiniteWorld

    model = SourceModel.from_log([0], [0], [1], [-1.0], [5], 2, 1)
    loc = localisation(model, np.zeros((2, 1)))
    assert loc.prior.tolist() == [1.0, 0.0]
    world = FiniteWorld.from_deterministic(np.array([[1], [0]]), -np.ones((2, 1)),
                                           np.zeros((2, 1), bool), np.array([1.0, 0.0]))
    one = np.ones((1, 1))
    arrays = HierarchyArrays(one, np.zeros((1, 1)), one, np.array([0, 1]), 0)
    res = QLearner(world, config=LearnerConfig(max_steps=6)).learn(
        2, seed=0, transfer=TransferPolicy(arrays, identification=loc))
    assert np.all(np.isfinite(res.transfer_run.state.belief))
