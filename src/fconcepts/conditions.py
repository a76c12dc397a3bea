"""The target conditions the runner knows: the paper's method, its ablations, controls and
known-mapping references (baselines issue).

Every condition turns the case's shared context (the source, its hierarchy, the world) and run
k's seed into a :class:`RunSetup`: the target's initial Q, an optional transfer policy and an
optional policy reuse. Run k of every condition draws from the same seed, so conditions are
compared run by run. Conditions marked ``uses_mapping`` need the true world-state mapping that
the paper's method does without; they are references, never the method.

The exploration-only controls (issue 13: ``optimistic``, ``count-bonus``) carry nothing of the
source: they read the world's rewards (:func:`value_bound`, :func:`reward_magnitude`) and the
target learner's gamma, so that a transfer condition's gain can be set against what a mere
change of exploration gives.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fconcepts import identification as ident
from fconcepts import seeding
from fconcepts.errors import require
from fconcepts.hierarchy import Hierarchy
from fconcepts.identification import SourceModel
from fconcepts.transfer import PolicyReuse, TransferPolicy
from fconcepts.worlds.base import FiniteWorld


def _default(fn, name: str):
    """The default of ``fn``'s keyword ``name``."""
    return inspect.signature(fn).parameters[name].default


@dataclass(frozen=True)
class ConditionParams:
    """The parameters of the conditions (:mod:`fconcepts.conditions`): every one a field.

    Parameters
    ----------
    localisation_eps : float
        localisation: share of the prior mixed into every prediction of the filter.
    localisation_c0 : float
        localisation: pseudo-count of the emission estimate (chosen on development root
        seed 0 among 1, 30, 300, 1000, 3000 and 1e6; docs/identification.md).
    localisation_kappa : float
        localisation: tempering exponent of the emission.
    localisation_prune : float
        localisation-sparse: a tracked source state whose mass falls below this times the
        uniform share (1 / the number of source states the prior covers) moves to the floor.
    localisation_expand : float
        localisation-sparse: a floor holding more than this share is spread back onto the
        prior's support as tracked mass.
    commit_c0 : float
        localisation-commit: the emission's pseudo-count (chosen on development root seed 0
        among 300, 1000, 3000, 1e4, 1e5 and 1e6; docs/identification.md, round 3).
    short_advice : int
        localisation-short: advise while a state's most-tried action has fewer visits than
        this (chosen on root seed 0 among 5, 8, 10 and H; docs/identification.md).
    signature_level : int
        reward-signature: the level whose concepts are matched.
    signature_noise : float
        reward-signature: observation noise variance added to a concept's spread.
    model_level : int
        model-matching: the level whose concepts make the abstract model.
    reuse_psi : float
        pi-reuse: probability of following the past policy at an episode's start.
    reuse_upsilon : float
        pi-reuse: decay of that probability per step.
    count_bonus_beta : float or None
        count-bonus: beta of the bonus beta / sqrt(C + 1) added to Q in action selection
        (None: the rule, the world's largest |reward|; see count_bonus_beta()).
    """

    # the defaults are those of the functions the conditions call (their one home)
    localisation_eps: float = _default(ident.localisation, "eps")
    localisation_c0: float = _default(ident.localisation, "c0")
    localisation_kappa: float = _default(ident.localisation, "kappa")
    localisation_prune: float = _default(ident.localisation, "prune")
    commit_c0: float = 1e4
    localisation_expand: float = _default(ident.localisation, "expand")
    short_advice: int = 5
    signature_level: int = _default(ident.signature_identification, "level")
    signature_noise: float = _default(ident.signature_identification, "noise_var")
    model_level: int = _default(ident.model_matching, "level")
    reuse_psi: float = _default(PolicyReuse, "psi")
    reuse_upsilon: float = _default(PolicyReuse, "upsilon")
    count_bonus_beta: float | None = None

    def __post_init__(self) -> None:
        require(0.0 < self.localisation_eps < 1.0,
                f"localisation_eps must lie in (0, 1), got {self.localisation_eps}")
        require(self.localisation_c0 > 0.0 and self.localisation_kappa > 0.0
                and self.commit_c0 > 0.0,
                "localisation_c0, commit_c0 and localisation_kappa must be > 0")
        for name in ("short_advice", "signature_level", "model_level"):
            v = getattr(self, name)
            require(isinstance(v, int | np.integer) and v >= 1,
                    f"{name} must be an integer >= 1, got {v!r}")
        require(self.signature_noise > 0.0, "signature_noise must be > 0")
        require(0.0 <= self.reuse_psi <= 1.0 and 0.0 <= self.reuse_upsilon <= 1.0,
                "reuse_psi and reuse_upsilon must lie in [0, 1]")
        beta = self.count_bonus_beta
        require(beta is None or (isinstance(beta, int | float | np.integer | np.floating)
                                 and not isinstance(beta, bool) and np.isfinite(beta)
                                 and beta >= 0.0),
                "count_bonus_beta must be a finite number >= 0 (or None: the world's largest "
                f"|reward|), got {beta!r}")


@dataclass(frozen=True)
class CaseContext:
    """What every run of a case shares, computed once before the runs.

    ``source_percept`` and ``target_percept`` map world states to each agent's ids; only the
    known-mapping conditions and the measurements read the world state.
    """

    world: FiniteWorld
    hierarchy: Hierarchy
    source_Q: np.ndarray
    source_U: np.ndarray
    source_percept: np.ndarray
    target_percept: np.ndarray
    transfer_tau: float | None = None
    source_model: SourceModel | None = None  # the source's own empirical model (issue 7)
    params: ConditionParams = field(default_factory=ConditionParams)
    gamma: float | None = None  # the target learner's discount (optimistic's value bound)

    @property
    def n_target_ids(self) -> int:
        return int(self.target_percept.max()) + 1

    def policy(self, **kw) -> TransferPolicy:
        return TransferPolicy(self.hierarchy, tau=self.transfer_tau, **kw)

    def oracle_q(self) -> np.ndarray:
        """The source's Q carried to the target's ids through the true mapping (mean over the
        world states that share a target id)."""
        m = self.world.n_actions
        q_world = self.source_Q[self.source_percept]
        out = np.zeros((self.n_target_ids, m))
        np.add.at(out, self.target_percept, q_world)
        counts = np.bincount(self.target_percept, minlength=self.n_target_ids)
        return out / np.maximum(counts, 1)[:, None]

    def source_greedy(self) -> np.ndarray:
        """The source's greedy action in every world state (ties: lowest action)."""
        return self.source_Q[self.source_percept].argmax(axis=1).astype(np.int64)

    def source_points(self) -> tuple[np.ndarray, np.ndarray]:
        """The source's functional point (q, u) of every world state (eq. 6); states with
        L = 0 get q = 0, u = 0."""
        Q = self.source_Q[self.source_percept]
        U = self.source_U[self.source_percept]
        L = np.linalg.norm(Q, axis=1, keepdims=True)
        safe = np.where(L > 0, L, 1.0)
        return np.where(L > 0, Q / safe, 0.0), np.where(L > 0, U / safe, 0.0)


@dataclass(frozen=True)
class RunSetup:
    """How one target run starts and acts: its initial Q, a transfer policy, a policy reuse,
    and the beta of a visit-count exploration bonus (``QLearner.learn(count_bonus=...)``; 0:
    none)."""

    q_init: np.ndarray | None = None
    transfer: TransferPolicy | None = None
    reuse: PolicyReuse | None = None
    count_bonus: float = 0.0


@dataclass(frozen=True)
class Condition:
    """A named condition: its description and how it sets up a run."""

    name: str
    description: str
    uses_mapping: bool
    setup: Callable[[CaseContext, np.random.SeedSequence], RunSetup]


def _paper(ctx, seed):
    p = ctx.policy()
    return RunSetup(p.initial_q(), p)


def _flat(ctx, seed):
    p = ctx.policy(levels="flat")
    return RunSetup(p.initial_q(), p)


def _top_init(ctx, seed):
    return RunSetup(ctx.policy().initial_q())


def shuffled_arrays(arrays, rng: np.random.Generator):
    """The hierarchy's action_values permuted among the concepts of each level."""
    av = np.array(arrays.action_values, dtype=np.float64)
    off = arrays.level_offsets
    for lo, hi in zip(off[:-1], off[1:], strict=True):
        av[lo:hi] = av[lo + rng.permutation(hi - lo)]
    return arrays._replace(action_values=av)


def _shuffled(ctx, seed):
    # a permutation per run, from the run's own stream (so it is paired and reproducible)
    p = TransferPolicy(shuffled_arrays(ctx.hierarchy.to_arrays(), seeding.shuffled(seed)),
                       tau=ctx.transfer_tau)
    return RunSetup(p.initial_q(), p)


# -- exploration-only controls (issue 13). They read the world's outcome rewards and the
# target learner's gamma, never the source's tables, its hierarchy or a mapping.

def _outcome_rewards(world: FiniteWorld) -> tuple[np.ndarray, np.ndarray]:
    """The rewards of the world's outcomes that can happen (probability > 0): of those that
    go on and of those that end the episode."""
    live = world.prob > 0.0
    return world.reward[live & ~world.terminal], world.reward[live & world.terminal]


def value_bound(world: FiniteWorld, gamma: float) -> float:
    """The largest discounted return an episode of ``world`` can collect, from its outcome
    rewards and terminal flags alone (no dynamics; nothing of the source): the ``optimistic``
    control's initial Q.

    An episode is a run of outcomes that go on, each with reward at most ``a`` (the largest
    reward of such an outcome), ended or not by one that ends it, with reward at most ``b``.
    Ended at step T its return is at most ``a (1 - gamma^(T-1)) / (1 - gamma) + gamma^(T-1)
    b``; never ended, ``a / (1 - gamma)``. The supremum over T is::

        bound = max(b, a / (1 - gamma))

    (without ``b`` when no outcome ends an episode, without the second term when every outcome
    does), so ``bound >= Q*(s, a)`` for every pair. It is the usual ``r_max / (1 - gamma)``
    (``r_max`` the largest reward of any outcome) when the largest reward can be had without
    ending the episode, and tighter when it ends it: the paper's taxi (its +100 pickup goes
    on) gets ``100 / (1 - 0.9) = 1000``; the grid world (+100 only on entering the goal,
    which ends the episode; -1 and -10 otherwise) gets 100, not 1000. With every reward <= 0
    the bound is <= 0 (``r_max`` itself when the best reward ends the episode): an episode can
    only lose by going on.

    ``gamma = 1``: ``a / (1 - gamma)`` is taken as 0 for ``a = 0`` and -inf for ``a < 0`` (a
    never-ending episode loses without bound); ``a > 0``, or ``a < 0`` with no outcome that
    ends an episode, has no finite bound: an error says so (use gamma < 1).
    """
    require(0.0 <= gamma <= 1.0, f"gamma must lie in [0, 1], got {gamma}")
    go_on, end = _outcome_rewards(world)
    b = float(end.max()) if end.size else -np.inf
    a = float(go_on.max()) if go_on.size else -np.inf
    if gamma < 1.0 or a == -np.inf:
        forever = a / (1.0 - gamma) if gamma < 1.0 else -np.inf
    else:
        forever = np.inf if a > 0.0 else (0.0 if a == 0.0 else -np.inf)
    bound = max(b, forever)
    require(np.isfinite(bound),
            f"optimistic: {world.name} has no finite value bound at gamma = {gamma} "
            + ("(a reward > 0 that does not end the episode can be collected forever)"
               if bound > 0 else "(no outcome ends an episode and every reward is < 0)")
            + "; use gamma < 1")
    return float(bound)


def reward_magnitude(world: FiniteWorld) -> float:
    """The world's largest |reward| over the outcomes that can happen (probability > 0)."""
    go_on, end = _outcome_rewards(world)
    return float(np.abs(np.concatenate([go_on, end])).max(initial=0.0))


def count_bonus_beta(world: FiniteWorld, params: ConditionParams | None = None) -> float:
    """The beta of the ``count-bonus`` control: ``params.count_bonus_beta`` if given, else
    the rule ``beta = max |r|``, the world's largest |reward| (:func:`reward_magnitude`).

    Why this rule. The bonus ``beta / sqrt(C(s, a) + 1)`` is added to Q, so beta must be in
    the world's reward units (a fixed number would swamp a world of rewards of 0.01 and vanish
    in one of 1000); the largest |reward| is the one scale every world has, read from its
    outcome table before anything runs, never tuned on results. With it, a state's untried
    action outranks a once-tried one by ``0.29 beta`` (29 in the paper's worlds, beta = 100,
    against temperatures of 1 to 2: the softmax tries a state's actions about once each before
    their values decide), and the bonus gap between ``c`` and ``c + 1`` visits, about ``beta /
    (2 (c + 1)^1.5)``, falls below the paper's step reward (1) after about 13 visits. A world
    whose rewards are all 0 gets beta = 0: the paper's learner.
    """
    given = None if params is None else params.count_bonus_beta
    return reward_magnitude(world) if given is None else float(given)


def _optimistic(ctx, seed):
    require(ctx.gamma is not None, "optimistic needs the target learner's gamma "
                                   "(CaseContext.gamma)")
    return RunSetup(np.full(ctx.world.n_actions, value_bound(ctx.world, ctx.gamma)))


def _count_bonus(ctx, seed):
    return RunSetup(count_bonus=count_bonus_beta(ctx.world, ctx.params))


def _oracle_q(ctx, seed):
    return RunSetup(ctx.oracle_q())


def _pi_reuse(ctx, seed):
    return RunSetup(reuse=PolicyReuse(ctx.source_greedy(), psi=ctx.params.reuse_psi,
                                      upsilon=ctx.params.reuse_upsilon))


def _oracle_query(ctx, seed):
    p = ctx.policy(query_points=ctx.source_points())
    return RunSetup(p.initial_q(), p)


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
                  gate=0.0, true_state=False, sparse=False, commit=False):
    key = f"localisation-{sample}-{gate}-{true_state}-{sparse}-{commit}"
    pr = ctx.params

    def make():
        loc = ident.localisation(_model(ctx), ctx.source_Q, eps=pr.localisation_eps,
                                 c0=pr.commit_c0 if commit else pr.localisation_c0,
                                 kappa=pr.localisation_kappa,
                                 sample=sample, gate=gate, sparse=sparse,
                                 prune=pr.localisation_prune, expand=pr.localisation_expand,
                                 commit=commit)
        # oracle-state: the same advice with the true source state (known mapping)
        return ident.oracle_state(loc, ctx.source_percept) if true_state else loc

    loc = _cached(ctx, key, make)
    p = TransferPolicy(ctx.hierarchy, tau=ctx.transfer_tau, identification=loc,
                       handover=handover, advise_visits=advise_visits, fade=fade)
    return RunSetup(_unit_top(ctx), p)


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
    Condition("model-matching", "localisation's filter over the abstract model of the "
              "level-1 concepts (their pooled dynamics and rewards) instead of the source's "
              "states; advice = the believed concepts' mean source Q", False, _model_matching),
    Condition("scaled-handover", "scaled-advice, and Q(s) seeded with the advised values "
              "when the advice of s ends", False,
              lambda ctx, seed: _scaled_advice(ctx, seed, handover="seed")),
)


CONDITIONS: dict[str, Condition] = {c.name: c for c in (
    Condition("none", "Q = 0, no transfer (the paper's baseline)", False,
              lambda ctx, seed: RunSetup()),
    Condition("hierarchy", "the paper's method: level H - M while M < H (SPEC 7)", False,
              _paper),
    Condition("flat", "level-1 concepts only, while M < H", False, _flat),
    Condition("top-init", "Q initialised from the top concept; no concept used afterwards",
              False, _top_init),
    Condition("shuffled", "the paper's method with action_values permuted among the concepts "
              "of each level (control)", False, _shuffled),
    Condition("optimistic", "Q initialised everywhere to the world's value bound (the largest "
              "discounted return its outcome rewards allow: max(b, a / (1 - gamma)), a and b "
              "the largest rewards of outcomes that go on and that end the episode); the "
              "paper's learner otherwise (exploration-only control)", False, _optimistic),
    Condition("count-bonus", "the paper's learner choosing by softmax over Q(s,a) + beta / "
              "sqrt(C(s,a) + 1), beta = count_bonus_beta (default: the world's largest "
              "|reward|, its reward scale); updates unchanged (exploration-only control)",
              False, _count_bonus),
    Condition("oracle-q", "Q initialised from the source's Q through the true mapping "
              "(known-mapping bound)", True, _oracle_q),
    Condition("pi-reuse", "probabilistic policy reuse of the source's greedy policy through "
              "the true mapping, psi = reuse_psi (1), upsilon = reuse_upsilon (0.95) "
              "(Fernandez and Veloso 2006)", True,
              _pi_reuse),
    Condition("oracle-query", "the paper's method, concepts looked up with the source's point "
              "of the true state (diagnostic)", True, _oracle_query),
    Condition("oracle-state", "localisation's own advice (schedule, units) with the true "
              "source state in place of the posterior: the source's Q of the true state while "
              "M < H (known mapping, diagnostic: the identification gap, like for like)", True,
              lambda ctx, seed: _localisation(ctx, seed, true_state=True)),
    Condition("oracle-state-short", "localisation-short's advice with the true source state "
              "(known mapping, diagnostic)", True,
              lambda ctx, seed: _localisation(ctx, seed, advise_visits=ctx.params.short_advice,
                                              true_state=True)),
    *IDENTIFICATION,
)}

#: The project's best mapping-free condition, of which ``mapping-free`` is an alias (issue
#: 14). Round 3's rule: among the mapping-free conditions that ``oracle-state`` is the
#: yardstick of (the same schedule, hand-over and units with the true state), the one with the
#: highest mean over the two case studies of its jumpstart's ratio to ``oracle-state``'s, on
#: development seed 0 (``fconcepts compare all --runs 500``): localisation-commit 0.947 and
#: 0.688 (mean 0.818), localisation-sparse 0.955 and 0.154, localisation 0.954 and 0.226
#: (docs/identification.md, round 3). (localisation-commit-explore, 0.947 and 0.693, has
#: another hand-over than oracle-state's; localisation-commit-short's yardstick is
#: oracle-state-short: 0.940 and 0.544 of oracle-state's.) Round 2 chose localisation.
MAPPING_FREE = "localisation-commit"
CONDITIONS["mapping-free"] = Condition(
    "mapping-free", f"alias of `{MAPPING_FREE}`, the project's best mapping-free condition "
    "(chosen on development seed 0, docs/identification.md)", False,
    CONDITIONS[MAPPING_FREE].setup)

#: The condition parameters chosen by looking at results, the conditions that use them and
#: the seeds they were chosen on (SPEC 10; docs/identification.md). The reports print them.
CHOSEN: dict[str, tuple[tuple[str, ...], str]] = {
    "localisation_c0": (
        tuple(c for c in CONDITIONS if c.startswith("localisation")
              and not c.startswith("localisation-commit")) + ("posterior-sampling",
                                                                "model-matching"),
        "development root seed 0 (60 taxi runs) among 1, 30, 300, 1000, 3000 and 1e6"),
    "commit_c0": (
        ("localisation-commit", "localisation-commit-short", "localisation-commit-explore",
         "mapping-free"),
        "development root seed 0 (200 taxi runs) among 300, 1000, 3000, 1e4, 1e5 and 1e6"),
    "short_advice": (("localisation-short", "oracle-state-short", "localisation-commit-short"),
                     "development root seed 0 (200 runs) among 5, 8, 10 and H"),
}


#: The controls: conditions that change what the target does without carrying the source's
#: knowledge of the task (``shuffled`` keeps the hierarchy's shape with its values permuted;
#: the exploration-only controls change only how the target explores).
CONTROLS = ("shuffled", "optimistic", "count-bonus")
#: The groups of :func:`group`, in the order the figures and tables show them.
GROUPS = ("baseline", "mapping-free", "known-mapping", "control")


def group(name: str) -> str:
    """The group of a condition: ``baseline`` (``none``), ``known-mapping`` (it reads the true
    state mapping: a reference, never the method), ``control`` (:data:`CONTROLS`) or
    ``mapping-free`` (the paper's method, its ablations and the identification methods)."""
    require(name in CONDITIONS, f"unknown condition {name!r}; known: {', '.join(CONDITIONS)}")
    if name == "none":
        return "baseline"
    if CONDITIONS[name].uses_mapping:
        return "known-mapping"
    return "control" if name in CONTROLS else "mapping-free"


#: The exploration-only controls: they change how the target explores and read nothing of the
#: source, so a transfer condition's gain beyond theirs is more than a change of exploration.
EXPLORATION = ("optimistic", "count-bonus")


def uses_source(name: str) -> bool:
    """Whether a condition needs the trained source (its time counts in the total time):
    every condition but ``none`` and the exploration-only controls."""
    return name != "none" and name not in EXPLORATION
