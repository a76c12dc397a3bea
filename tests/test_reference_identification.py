"""The learning kernel with every transfer condition and option, identification included,
against the pure-Python reference :mod:`fconcepts.reference_identification`, bit for bit: Q, U,
C, the Welford accumulators, returns, lengths, cuts, advised counters (per episode and per
level, scored against the optimal actions), the run's identification state and the random
stream's state after the run (issue 12).

Short runs (a few episodes) of every condition of :mod:`fconcepts.conditions`, as the runner
builds them, and of the options no condition uses (gate, fading, ``untried`` hand-over, other
kappa / eps / c0, advice beyond H, a transfer tau, flat levels with a hand-over, ...), in both
case studies (a small source: a few hundred episodes, four thresholds) and in small random
worlds (``small-*``: the contexts the mutation check runs with numba's JIT disabled, see
``docs/mutation.md``). Each variant also names the branches its run must take (the
reference's ``events``), so that no comparison passes for want of running the code.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from fconcepts import identification as ident
from fconcepts import reference_identification as ri
from fconcepts.conditions import CONDITIONS
from fconcepts.conditions_base import CaseContext, ConditionParams, RunSetup
from fconcepts.evaluation import optimal_actions
from fconcepts.experiments import (
    ProtocolConfig,
    case_context,
    make_case,
    seeds,
    train_source,
)
from fconcepts.functional import points_from_qtable
from fconcepts.hierarchy import Hierarchy
from fconcepts.learning import LearnerConfig, QLearner, learn, rng_state
from fconcepts.transfer import TransferPolicy
from fconcepts.worlds import FiniteWorld

CASES = {  # case: (thresholds: four levels, so that hand-overs come soon; source episodes)
    "gridworld": ((0.05, 0.2, 0.5, 0.9), 200),
    "taxi": ((0.04, 0.1, 0.35, 0.9), 300),
}
SMALL = ("small-0", "small-1")
EPISODES, MAX_STEPS = 5, 150


# -- contexts -------------------------------------------------------------------------------

def case_study(name: str) -> SimpleNamespace:
    thresholds, source_episodes = CASES[name]
    # the taxi's bisimulation metric takes 30 s to its fixed point; the comparison needs a
    # matching (the truth array bisimulation advises with), not the fixed point: 3 sweeps
    params = ConditionParams(bisimulation_max_iter=3) if name == "taxi" else ConditionParams()
    cfg = ProtocolConfig(case=name, runs=1, episodes=EPISODES, thresholds=thresholds,
                         source_episodes=source_episodes, condition_params=params)
    world, perceptions = make_case(cfg)
    ctx = case_context(cfg, world, perceptions, train_source(cfg, world, perceptions))
    return SimpleNamespace(ctx=ctx, learner=dataclasses.replace(cfg.learner, max_steps=MAX_STEPS),
                           optimal=optimal_actions(world, cfg.learner.gamma),
                           seed=seeds(cfg)[1][0], episodes=EPISODES)


def small_world(rng: np.random.Generator, S: int = 8, m: int = 3,
                unreachable: bool = False) -> FiniteWorld:
    """Random dynamics over S states with the few discrete rewards of the paper's worlds (so
    that the filter's rewards match), some pairs ending the episode, action noise 0.2; with
    ``unreachable``, state 0 neither starts an episode nor follows any state (so the source
    never tries it and the filter never gives it mass)."""
    ns = rng.integers(1 if unreachable else 0, S, (S, m))
    rw = rng.choice([-1.0, -1.0, -5.0, 2.0], (S, m))
    te = rng.random((S, m)) < 0.12
    rw[te] = 10.0
    start = rng.dirichlet(np.ones(S))
    if unreachable:
        start[0] = 0.0
        start /= start.sum()
    return FiniteWorld.from_deterministic(ns, rw, te, start, noise=0.2)


def small(name: str) -> SimpleNamespace:
    """A small random world; the source learns it with its world states as ids (briefly, so
    that some pairs stay untried), the target sees the states permuted (small-0) or two of
    them aliased and state 0 unreachable (small-1); a three-level hierarchy of the source's
    points."""
    k = int(name.split("-")[1])
    rng = np.random.default_rng(7 + k)
    world = small_world(rng, unreachable=k == 1)
    cfg = LearnerConfig(max_steps=40)
    src = learn(world, 30, config=cfg, seed=k, record_outcomes=True)
    model = ident.SourceModel.from_outcome_counts(world, np.arange(world.n_states),
                                                  src.outcome_counts, starts=src.start_counts)
    hierarchy = Hierarchy.build(points_from_qtable(src.Q, src.U, src.C), (0.05, 0.3, 2.0))
    target = rng.permutation(world.n_states)
    if k == 1:
        target = np.minimum(target, world.n_states - 2)  # ids 6 and 7 become one id
    learner = LearnerConfig(max_steps=30)
    ctx = CaseContext(world, hierarchy, src.Q, src.U, np.arange(world.n_states), target,
                      source_model=model, params=ConditionParams(short_advice=2),
                      gamma=learner.gamma)
    return SimpleNamespace(ctx=ctx, learner=learner,
                           optimal=optimal_actions(world, 0.9),
                           seed=np.random.SeedSequence(k), episodes=6)


@pytest.fixture(scope="module", params=[*CASES, *SMALL])
def context(request):
    return case_study(request.param) if request.param in CASES else small(request.param)


# -- variants: every condition, then the options no condition uses ---------------------------

def _loc(ctx, **kw):
    pr = ctx.params
    kw = {"eps": pr.localisation_eps, "c0": pr.localisation_c0,
          "kappa": pr.localisation_kappa, **kw}
    return ident.localisation(ctx.source_model, ctx.source_Q, **kw)


def _mm(ctx, **kw):
    return ident.model_matching(ctx.hierarchy, ctx.source_model, ctx.source_Q, **kw)


def _sig(ctx, level=1):
    return ident.signature_identification(ctx.hierarchy, ctx.source_model, level=level)


def _run(policy, q_init=None):
    return RunSetup(policy.initial_q() if q_init is None else q_init, policy)


def _scaled(ctx):
    return ident.scaled_arrays(ctx.hierarchy.to_arrays(),
                               ident.concept_norms(ctx.hierarchy, ctx.source_Q))


EXTRAS = {
    "oracle-state seed, sampling, gate": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=ident.oracle_state(_loc(c, sample=True, gate=0.5),
                                                       c.source_percept),
        handover="seed")), {"oracle_state", "sampled", "handover"}),
    "oracle-state sparse commit seed": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=ident.oracle_state(_loc(c, sparse=True, commit=True),
                                                       c.source_percept),
        handover="seed", advise_visits=2)), {"oracle_state", "handover"}),
    "localisation gate": (lambda c: _run(TransferPolicy(c.hierarchy, identification=_loc(
        c, gate=0.8))), {"advised", "gate-declined"}),
    "localisation fade": (lambda c: _run(TransferPolicy(c.hierarchy, identification=_loc(c),
                                                        fade=True)), {"advised", "fade-declined"}),
    "localisation untried": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c), handover="untried")), {"handover"}),
    "localisation kappa eps c0": (lambda c: _run(TransferPolicy(c.hierarchy, identification=_loc(
        c, kappa=0.5, eps=0.2, c0=3.0))), {"advised"}),
    "localisation emission overflow": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, kappa=200.0, c0=0.01))),
        {"advised", "emission-fallback"}),
    "localisation beyond H, tau, zero init": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c), advise_visits=c.hierarchy.n_levels + 3, tau=0.5,
        init="zero")), {"advised"}),
    "posterior-sampling gate fade seed": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, sample=True, gate=0.8), fade=True,
        handover="seed")), {"sampled", "gate-declined", "fade-declined", "handover"}),
    "model-matching sample explore": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_mm(c, sample=True), handover="explore")),
        {"sampled", "handover"}),
    "localisation-sparse sample gate seed": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, sparse=True, sample=True, gate=0.5),
        handover="seed")), {"sampled", "handover", "expanded"}),
    "localisation-sparse promoted, fade, untried": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, sparse=True, c0=3.0, eps=0.2), fade=True,
        handover="untried")), {"promoted", "expanded", "fade-declined", "handover"}),
    "localisation-sparse no pruning, gate": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, sparse=True, prune=0.0, expand=0.9, gate=0.9))),
        {"gate-declined", "expanded"}),
    "localisation-commit seed, fade": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, sparse=True, commit=True, c0=3.0), fade=True,
        handover="seed")), {"committed", "redrawn", "handover", "fade-declined"}),
    "localisation-commit-lazy first visits, c0 3": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, sparse=True, commit=True, lazy=True, c0=3.0),
        advise_visits=1)), {"committed", "rested", "redrawn"}),
    "localisation-commit-lazy smoothed, first visits": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, sparse=True, commit=True, lazy=True, smooth=True,
                                         c0=3.0), advise_visits=1)),
        {"committed", "rested", "smoothed"}),
    "localisation-commit-mode redrawn, c0 3": (lambda c: _run(TransferPolicy(
        c.hierarchy, identification=_loc(c, sparse=True, commit=True, commit_mode=True, c0=3.0))),
        {"committed", "redrawn"}),
    "hierarchy fade seed": (lambda c: _run(TransferPolicy(c.hierarchy, fade=True,
                                                          handover="seed")),
                            {"fade-declined", "handover"}),
    "hierarchy untried short": (lambda c: _run(TransferPolicy(c.hierarchy, handover="untried",
                                                              advise_visits=2)), {"handover"}),
    "flat tau explore": (lambda c: _run(TransferPolicy(c.hierarchy, levels="flat", tau=0.3,
                                                       handover="explore")), {"handover"}),
    "oracle-query flat": (lambda c: _run(TransferPolicy(c.hierarchy, levels="flat",
                                                        query_points=c.source_points())),
                          {"advised"}),
    "oracle-query seed": (lambda c: _run(TransferPolicy(c.hierarchy, handover="seed",
                                                        query_points=c.source_points())),
                          {"handover"}),
    "reward-signature level 2 untried": (lambda c: _run(TransferPolicy(
        _scaled(c), identification=_sig(c, level=2), handover="untried")),
        {"signature", "handover"}),
    "reward-signature flat": (lambda c: _run(TransferPolicy(
        _scaled(c), identification=_sig(c), levels="flat")), {"signature"}),
    "reward-signature seed": (lambda c: _run(TransferPolicy(
        _scaled(c), identification=_sig(c), handover="seed")), {"signature", "handover"}),
}

REQUIRED = {  # what the run of a condition must do, beyond being advised if it has a policy
    "pi-reuse": {"reused"}, "reward-signature": {"signature"},
    "posterior-sampling": {"sampled"}, "localisation-handover": {"handover"},
    "localisation-explore": {"handover"}, "scaled-handover": {"handover"},
    "oracle-state": {"oracle_state"}, "oracle-state-short": {"oracle_state"},
    "bisimulation": {"oracle_state"},
    "count-bonus": {"bonus"}, "localisation-sparse": {"expanded"},
    "localisation-commit": {"committed", "redrawn"},
    "localisation-commit-explore": {"committed", "handover"},
    "localisation-commit-start": {"committed", "start-prior"},
    "localisation-commit-lazy": {"committed", "start-prior", "rested", "resumed"},
    "localisation-commit-tight": {"committed", "start-prior"},
    "localisation-commit-smooth": {"committed", "start-prior", "smoothed"},
    "localisation-commit-mode": {"committed", "start-prior", "smoothed"},
    "localisation-commit-mode-lazy": {"committed", "start-prior", "smoothed", "rested"},
    "localisation-commit-fast": {"committed", "start-prior", "rested"},
    "localisation-commit-budget": {"committed", "start-prior", "rested"},
}
VARIANTS = {
    **{name: (CONDITIONS[name].setup, REQUIRED.get(name, set())) for name in CONDITIONS},
    **{name: (lambda c, seed, make=make: make(c), req) for name, (make, req) in EXTRAS.items()},
}


# -- the comparison -------------------------------------------------------------------------

def run_both(context, setup: RunSetup, episodes: int | None = None):
    """The kernel (``QLearner.learn``) and the reference on the same run; returns the
    learner, its result and the reference's result and tables."""
    ctx, n = context.ctx, episodes or context.episodes
    agent = QLearner(ctx.world, ctx.target_percept, context.learner, q_init=setup.q_init)
    tables = {"Q": agent.Q.copy(), "U": agent.U.copy(), "C": agent.C.copy(),
              "mean": np.zeros_like(agent.Q), "m2": np.zeros_like(agent.Q)}
    policy = setup.transfer
    optimal = context.optimal if policy is not None else None
    res = agent.learn(n, seed=context.seed, transfer=policy, optimal=optimal,
                      reuse=setup.reuse, count_bonus=setup.count_bonus)
    state = ri.start_state(None if policy is None else policy.identification, agent.n_ids,
                           ctx.world.n_actions)
    ref = ri.run_episodes(ctx.world, ctx.target_percept, *tables.values(),
                          rng_state(context.seed), context.learner, n, policy, state,
                          optimal, setup.reuse, count_bonus=setup.count_bonus)
    return agent, res, ref, tables, state


def assert_bit_for_bit(agent, res, ref, tables, state) -> None:
    for f in ("returns", "lengths", "cut", "advised", "advised_optimal"):
        np.testing.assert_array_equal(getattr(res, f), getattr(ref, f), err_msg=f)
    if res.transfer_run is not None:  # without transfer the kernel's level counters are (1,)
        np.testing.assert_array_equal(res.level_advised, ref.level_advised)
        np.testing.assert_array_equal(res.level_optimal, ref.level_optimal)
    for f, got in (("Q", agent.Q), ("U", agent.U), ("C", agent.C), ("mean", agent._mean),
                   ("m2", agent._m2)):
        np.testing.assert_array_equal(got, tables[f], err_msg=f)
    assert [int(v) for v in agent._rng] == ref.rng_state
    if res.transfer_run is not None:
        for f, got, want in zip(state._fields, res.transfer_run.state, state, strict=True):
            np.testing.assert_array_equal(got, want, err_msg=f)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_kernel_equals_reference_bit_for_bit(context, variant):
    make, required = VARIANTS[variant]
    setup = make(context.ctx, context.seed)
    agent, res, ref, tables, state = run_both(context, setup)
    assert_bit_for_bit(agent, res, ref, tables, state)
    if setup.transfer is not None:
        required = required | {"advised"}
    missing = {e for e in required if not ref.events[e]}
    assert not missing, f"{variant}: the run never took {missing} ({dict(ref.events)})"


@pytest.mark.parametrize("lazy", [False, True])
def test_smoothing_where_a_cut_episodes_last_reward_could_end_one(lazy):
    """A world whose episodes end with the reward of its other steps (-1), cut after 10
    steps: the end's message is for episodes that ended, not for cut ones whose last reward
    an ending could also give; with the resting filter, not where the filter rested. The
    kernel equals the reference bit for bit, and the run smoothed, cut and (resting) rested."""
    rng = np.random.default_rng(4)
    S, m = 8, 2
    te = rng.random((S, m)) < 0.12
    world = FiniteWorld.from_deterministic(rng.integers(0, S, (S, m)), np.full((S, m), -1.0),
                                           te, np.full(S, 1.0 / S), noise=0.2)
    src = learn(world, 40, config=LearnerConfig(max_steps=30), seed=1, record_outcomes=True)
    model = ident.SourceModel.from_outcome_counts(world, np.arange(S), src.outcome_counts,
                                                  starts=src.start_counts)
    hierarchy = Hierarchy.build(points_from_qtable(src.Q, src.U, src.C), (0.05, 0.3, 2.0))
    ctx = CaseContext(world, hierarchy, src.Q, src.U, np.arange(S), rng.permutation(S),
                      source_model=model, params=ConditionParams(), gamma=0.9)
    loc = ident.localisation(model, src.Q, c0=3.0, sparse=True, commit=True, lazy=lazy,
                             smooth=True)
    context = SimpleNamespace(ctx=ctx, learner=LearnerConfig(max_steps=10),
                              optimal=optimal_actions(world, 0.9),
                              seed=np.random.SeedSequence(5), episodes=30)
    setup = _run(TransferPolicy(hierarchy, identification=loc, advise_visits=3 if lazy else 5))
    agent, res, ref, tables, state = run_both(context, setup)
    assert_bit_for_bit(agent, res, ref, tables, state)
    assert res.cut.any() and not res.cut.all()
    missing = {e for e in {"smoothed", *(("rested", "resumed") if lazy else ())}
               if not ref.events[e]}
    assert not missing, dict(ref.events)


@pytest.mark.parametrize("variant", ["localisation", "model-matching", "posterior-sampling"])
def test_generic_prediction_equals_reference(context, variant, monkeypatch):
    """With the model's split by reward off (more distinct rewards than the split takes), the
    kernel's filter runs its loop over every outcome: the same numbers."""
    monkeypatch.setattr(ident, "MAX_REWARD_CLASSES", 0)
    setup = CONDITIONS[variant].setup(context.ctx, None)
    n_actions = context.ctx.world.n_actions
    assert setup.transfer.identification.kernel_bundle(n_actions).rew.size == 0
    assert_bit_for_bit(*run_both(context, setup))


def test_a_resting_filter_whose_advice_never_ends_is_the_filter(context):
    """The resting filter rests only in ids whose advice has ended: where no advice ends
    (advise_visits beyond any visit count of the run), its run is the filter's, bit for bit:
    the same returns, tables, soft counts and random stream."""
    ctx = context.ctx
    runs = []
    for lazy in (False, True):
        policy = TransferPolicy(ctx.hierarchy, identification=_loc(
            ctx, sparse=True, commit=True, start=True, lazy=lazy, c0=3.0),
            advise_visits=10**6)
        agent = QLearner(ctx.world, ctx.target_percept, context.learner,
                         q_init=policy.initial_q())
        runs.append((agent, agent.learn(context.episodes, seed=context.seed, transfer=policy)))
    (a0, r0), (a1, r1) = runs
    np.testing.assert_array_equal(r0.returns, r1.returns)
    np.testing.assert_array_equal(r0.advised, r1.advised)
    np.testing.assert_array_equal(a0.Q, a1.Q)
    for f, got, want in zip(r0.transfer_run.state._fields, r1.transfer_run.state,
                            r0.transfer_run.state, strict=True):
        np.testing.assert_array_equal(got, want, err_msg=f)
    assert [int(v) for v in a0._rng] == [int(v) for v in a1._rng]
    assert r0.advised.sum() == r0.lengths.sum()  # advised throughout: nothing rested


def test_a_continued_run_equals_the_reference_continued(context):
    """Two ``learn`` calls of one transfer run (its identification state, the temperature's
    episode count and the random stream go on) against two reference calls."""
    ctx = context.ctx
    policy = TransferPolicy(ctx.hierarchy, identification=_loc(ctx, gate=0.3), fade=True,
                            handover="explore")
    agent = QLearner(ctx.world, ctx.target_percept, context.learner, q_init=policy.initial_q())
    tables = [agent.Q.copy(), agent.U.copy(), agent.C.copy(), np.zeros_like(agent.Q),
              np.zeros_like(agent.Q)]
    first = agent.learn(2, seed=context.seed, transfer=policy)
    second = agent.learn(3, transfer=first.transfer_run)
    state = ri.start_state(policy.identification, agent.n_ids, ctx.world.n_actions)
    ref1 = ri.run_episodes(ctx.world, ctx.target_percept, *tables, rng_state(context.seed),
                           context.learner, 2, policy, state)
    ref2 = ri.run_episodes(ctx.world, ctx.target_percept, *tables,
                           np.array(ref1.rng_state, np.uint64), context.learner, 3, policy,
                           state, counter0=2)
    np.testing.assert_array_equal(np.concatenate([first.returns, second.returns]),
                                  np.concatenate([ref1.returns, ref2.returns]))
    np.testing.assert_array_equal(second.advised, ref2.advised)
    np.testing.assert_array_equal(agent.Q, tables[0])
    np.testing.assert_array_equal(agent.C, tables[2])
    for got, want in zip(second.transfer_run.state, state, strict=True):
        np.testing.assert_array_equal(got, want)
    assert [int(v) for v in agent._rng] == ref2.rng_state
