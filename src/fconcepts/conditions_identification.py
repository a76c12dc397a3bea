"""The mapping-free identification conditions (issue 7; ``docs/identification.md``): the
target advised with the source's knowledge through an identification of its states that reads
only the source's concepts, its Q and its own empirical model, never the world state or a
mapping.

:data:`IDENTIFICATION` lists them (scaled advice, reward signatures, localisation and its
variants, posterior sampling, the sparse filter and its committed hypothesis, model matching);
:data:`fconcepts.conditions.CONDITIONS` registers them after the known-mapping references,
whose ``oracle-state`` conditions run :func:`_localisation`'s advice with the true source
state, and before :data:`KNOWN_MODEL`: ``bisimulation``, the same advice with the source
state that the bisimulation metric matches with the target's id given the target's true model
(:func:`bisimulation_truth`; not mapping-free: it reads the world's outcome tables). What a
case's runs share (a filter's inputs, scaled arrays, the metric) is computed once per case
(:func:`_cached`); each run's identification state is made by
:meth:`fconcepts.transfer.TransferPolicy.start_run`.
"""

from __future__ import annotations

import logging

import numpy as np

from fconcepts import bisimulation as bis
from fconcepts import identification as ident
from fconcepts.conditions_base import CaseContext, Condition, RunSetup
from fconcepts.errors import require
from fconcepts.source_model import SourceModel
from fconcepts.transfer import TransferPolicy

log = logging.getLogger(__name__)

# -- mapping-free identification (issue 7; docs/identification.md). These read only the
# source's concepts, its Q and its own empirical model, never the world state or a mapping.

def _cached(ctx: CaseContext, key: str, make):
    """A per-case value computed once (the context is shared by all runs of a case). Never a
    run's state: each run's identification state is made by ``TransferPolicy.start_run``."""
    cache = ctx.__dict__.setdefault("_ident_cache", {})
    if key not in cache:
        cache[key] = make()
    return cache[key]


def _model(ctx: CaseContext) -> SourceModel:
    require(ctx.source_model is not None,
            "this condition needs the source's empirical model (CaseContext.source_model)")
    return ctx.source_model


def _scaled(ctx: CaseContext):
    return _cached(ctx, "scaled", lambda: ident.scaled_arrays(
        ctx.hierarchy.to_arrays(), ident.concept_norms(ctx.hierarchy, ctx.source_Q)))


def _unit_top(ctx: CaseContext) -> np.ndarray:
    return np.array(ctx.hierarchy.top_concept().action_values, dtype=np.float64)


def _scaled_advice(ctx, seed, handover="off"):
    p = TransferPolicy(_scaled(ctx), tau=ctx.transfer_tau, handover=handover)
    return RunSetup(_unit_top(ctx), p)


def _reward_signature(ctx, seed, handover="off"):
    sig = _cached(ctx, "signature", lambda: ident.signature_identification(
        ctx.hierarchy, _model(ctx), level=ctx.params.signature_level,
        noise_var=ctx.params.signature_noise))
    p = TransferPolicy(_scaled(ctx), tau=ctx.transfer_tau, identification=sig,
                       handover=handover)
    return RunSetup(_unit_top(ctx), p)


def _localisation(ctx, seed, handover="off", advise_visits=None, sample=False, fade=False,
                  gate=0.0, true_state=False, sparse=False, commit=False, start=False,
                  truth="source", lazy=False, prune=None, smooth=False, commit_mode=False,
                  c0=None, eps=None, expand=None):
    pr = ctx.params
    prune = pr.localisation_prune if prune is None else prune  # the sparse filter's share
    c0 = (pr.commit_c0 if commit else pr.localisation_c0) if c0 is None else c0
    eps = pr.localisation_eps if eps is None else eps
    expand = pr.localisation_expand if expand is None else expand
    key = (f"localisation-{sample}-{gate}-{true_state}-{sparse}-{commit}-{start}-{truth}"
           f"{'-lazy' if lazy else ''}-{prune}{'-smooth' if smooth else ''}"
           f"{'-mode' if commit_mode else ''}-{c0}-{eps}-{expand}")

    def make():
        loc = ident.localisation(_model(ctx), ctx.source_Q, eps=eps, c0=c0,
                                 kappa=pr.localisation_kappa,
                                 sample=sample, gate=gate, sparse=sparse,
                                 prune=prune, expand=expand,
                                 commit=commit, start=start, lazy=lazy, smooth=smooth,
                                 commit_mode=commit_mode)
        if not true_state:
            return loc
        # oracle-state: the same advice with the true source state (known mapping);
        # bisimulation: with the source state its matching gives (known target model)
        states = ctx.source_percept if truth == "source" else bisimulation_truth(ctx)[1]
        return ident.oracle_state(loc, states)

    loc = _cached(ctx, key, make)
    p = TransferPolicy(ctx.hierarchy, tau=ctx.transfer_tau, identification=loc,
                       handover=handover, advise_visits=advise_visits, fade=fade)
    return RunSetup(_unit_top(ctx), p)


def _tight(ctx, seed, **options):
    """localisation-commit-tight's run (committed hypotheses, the start-state prior, the sparse
    filter pruning at ``tight_prune``), with more of :func:`_localisation`'s options."""
    return _localisation(ctx, seed, sparse=True, commit=True, start=True,
                         prune=ctx.params.tight_prune, **options)


def _model_matching(ctx, seed):
    pr = ctx.params
    mm = _cached(ctx, "model-matching", lambda: ident.model_matching(
        ctx.hierarchy, _model(ctx), ctx.source_Q, level=pr.model_level,
        eps=pr.localisation_eps, c0=pr.localisation_c0, kappa=pr.localisation_kappa))
    return RunSetup(_unit_top(ctx), TransferPolicy(ctx.hierarchy, tau=ctx.transfer_tau,
                                                   identification=mm))


IDENTIFICATION = (
    Condition("scaled-advice", "the paper's lookup, advising with action_values in the "
              "source's units (times the mean L of the states a concept covers)", False,
              _scaled_advice),
    Condition("reward-signature", "level-1 concept whose reward signature (the source's mean "
              "reward per action) best explains the target's rewards in the state; the "
              "paper's lookup before any try; scaled advice", False, _reward_signature),
    Condition("localisation", "a belief per target state over the source's own states, "
              "filtered with the source's empirical model; advice = posterior mean of the "
              "source's Q", False, _localisation),
    Condition("localisation-handover", "localisation, and Q(s) seeded with the posterior mean "
              "of the source's Q when the advice of s ends", False,
              lambda ctx, seed: _localisation(ctx, seed, handover="seed")),
    Condition("localisation-explore", "localisation, and the actions of s never tried raised "
              "to its best tried value when the advice of s ends (the target explores them)",
              False, lambda ctx, seed: _localisation(ctx, seed, handover="explore")),
    Condition("localisation-short", "localisation advising only the first `short_advice` "
              "(default 5) visits of a state (M < short_advice instead of M < H), so that the "
              "target's own exploration starts sooner", False,
              lambda ctx, seed: _localisation(ctx, seed,
                                              advise_visits=ctx.params.short_advice)),
    Condition("posterior-sampling", "localisation, advising with the source values of one "
              "source state drawn from the posterior at each advised step (Thompson sampling)",
              False, lambda ctx, seed: _localisation(ctx, seed, sample=True)),
    Condition("localisation-sparse", "localisation with the sparse filter: the posterior kept "
              "on its support (a state below a tenth of the uniform share pruned), the prior "
              "floor in closed form (another filter: docs/identification.md, round 3)", False,
              lambda ctx, seed: _localisation(ctx, seed, sparse=True)),
    Condition("localisation-commit", "localisation-sparse advising with a committed "
              "hypothesis: one source state drawn from the posterior, carried through the "
              "source's model, drawn again once the filter rules it out (c0 = commit_c0)",
              False, lambda ctx, seed: _localisation(ctx, seed, sparse=True, commit=True)),
    Condition("localisation-commit-short", "localisation-commit advising only the first "
              "`short_advice` (default 5) visits of a state", False,
              lambda ctx, seed: _localisation(ctx, seed, sparse=True, commit=True,
                                              advise_visits=ctx.params.short_advice)),
    Condition("localisation-commit-explore", "localisation-commit, and the actions of s never "
              "tried raised to its best tried value when the advice of s ends", False,
              lambda ctx, seed: _localisation(ctx, seed, sparse=True, commit=True,
                                              handover="explore")),
    Condition("localisation-commit-start", "localisation-commit with the start-state prior: "
              "each episode's belief starts from the source's own start-state counts instead "
              "of the prior over every state it tried", False,
              lambda ctx, seed: _localisation(ctx, seed, sparse=True, commit=True,
                                              start=True)),
    Condition("localisation-commit-lazy", "localisation-commit-start whose filter rests "
              "while the target is in an id whose advice has ended (the hypothesis carried "
              "by the source's model alone) and resumes from the carried hypothesis at the "
              "next id still advised: the resting filter", False,
              lambda ctx, seed: _localisation(ctx, seed, sparse=True, commit=True,
                                              start=True, lazy=True)),
    Condition("localisation-commit-tight", "localisation-commit-start whose sparse filter "
              "prunes a tracked state below `tight_prune` (0.3) of the uniform share instead "
              "of a tenth", False,
              lambda ctx, seed: _tight(ctx, seed)),
    Condition("localisation-commit-smooth", "localisation-commit-tight whose soft counts are "
              "smoothed at each episode's end (a backward pass through the source's model), so "
              "that what a pickup or a dropoff reveals reaches the ids visited before it", False,
              lambda ctx, seed: _tight(ctx, seed, smooth=True)),
    Condition("localisation-commit-mode", "localisation-commit-smooth whose hypothesis, at an "
              "episode's start and when the filter rules the last one out, is the posterior's "
              "most believed tracked state instead of a draw from it", False,
              lambda ctx, seed: _tight(ctx, seed, smooth=True, commit_mode=True)),
    Condition("localisation-commit-mode-lazy", "localisation-commit-mode whose filter rests "
              "while the target is in an id whose advice has ended, as "
              "localisation-commit-lazy's", False,
              lambda ctx, seed: _tight(ctx, seed, smooth=True, commit_mode=True, lazy=True)),
    Condition("localisation-commit-fast", "localisation-commit-mode-lazy without smoothing: "
              "the posterior's mode as each hypothesis and the resting filter, with no "
              "backward pass at an episode's end (about 2.5 times the alias's taxi speed)", False,
              lambda ctx, seed: _tight(ctx, seed, commit_mode=True, lazy=True)),
    Condition("localisation-commit-budget", "localisation-commit-fast with its own emission "
              "pseudo-count, mixing and expansion shares (`budget_c0` 3000, `budget_eps` 0.03, "
              "`budget_expand` 0.9): the largest jumpstart found within goal 5's speed budget "
              "(0.25 of none's taxi steps per second, with a tenth's margin)", False,
              lambda ctx, seed: _tight(ctx, seed, commit_mode=True, lazy=True,
                                       c0=ctx.params.budget_c0, eps=ctx.params.budget_eps,
                                       expand=ctx.params.budget_expand)),
    Condition("model-matching", "localisation's filter over the abstract model of the "
              "level-1 concepts (their pooled dynamics and rewards) instead of the source's "
              "states; advice = the believed concepts' mean source Q", False, _model_matching),
    Condition("scaled-handover", "scaled-advice, and Q(s) seeded with the advised values "
              "when the advice of s ends", False,
              lambda ctx, seed: _scaled_advice(ctx, seed, handover="seed")),
)


# -- the known-model reference (issue 14; docs/identification.md): it reads the target's true
# model (the world's outcome tables through the target's sensor), never the mapping.

def bisimulation_truth(ctx: CaseContext) -> tuple[bis.BisimulationMetric, np.ndarray]:
    """The bisimulation metric between the source's empirical model and the target's true
    model, and the source id its matching gives every world state (``matching[target id]``),
    computed once per case (before any run, so outside every run's timing)."""
    def make():
        require(ctx.gamma is not None, "bisimulation needs the target learner's gamma "
                                       "(CaseContext.gamma): its c_T")
        pr = ctx.params
        metric = bis.bisimulation_metric(_model(ctx), ctx.world, ctx.target_percept,
                                         c_t=ctx.gamma, tol=pr.bisimulation_tol,
                                         max_iter=pr.bisimulation_max_iter)
        states = metric.nearest_source()[ctx.target_percept]
        # a measurement, logged only: it reads the true mapping
        log.info("bisimulation: the matching gives %.3f of the world states their own source "
                 "state", float(np.mean(states == ctx.source_percept)))
        return metric, states

    return _cached(ctx, "bisimulation", make)


KNOWN_MODEL = (
    Condition("bisimulation", "oracle-state's advice (schedule, units, hand-over) with the "
              "source state nearest to the target's id in the bisimulation metric between "
              "the source's empirical model and the target's true model (Castro and Precup "
              "2010) in place of the true one: the known-model reference, no mapping", True,
              lambda ctx, seed: _localisation(ctx, seed, true_state=True,
                                              truth="bisimulation"),
              knows="the target's true model (its world's outcome tables), not the mapping",
              applies=bis.exact_model_reason),
)
