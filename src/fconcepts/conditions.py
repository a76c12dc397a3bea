"""The target conditions the runner knows: the paper's method, its ablations, controls and
known-mapping references (baselines issue).

Every condition turns the case's shared context (the source, its hierarchy, the world) and run
k's seed into a :class:`~fconcepts.conditions_base.RunSetup`: the target's initial Q, an
optional transfer policy and an optional policy reuse (what a condition is made of:
:mod:`fconcepts.conditions_base`). Run k of every condition draws from the same seed, so
conditions are compared run by run. Conditions marked ``uses_mapping`` need the true
world-state mapping that the paper's method does without; they are references, never the
method. The mapping-free identification conditions are in
:mod:`fconcepts.conditions_identification`; this module registers every condition
(:data:`CONDITIONS`) and groups them (:func:`group`).

The exploration-only controls (issue 13: ``optimistic``, ``count-bonus``) carry nothing of the
source: they read the world's rewards (:func:`value_bound`, :func:`reward_magnitude`) and the
target learner's gamma, so that a transfer condition's gain can be set against what a mere
change of exploration gives.
"""

from __future__ import annotations

import numpy as np

from fconcepts import seeding
from fconcepts.conditions_base import Condition, ConditionParams, RunSetup
from fconcepts.conditions_identification import IDENTIFICATION, KNOWN_MODEL, _localisation
from fconcepts.errors import require
from fconcepts.transfer import PolicyReuse, TransferPolicy
from fconcepts.worlds.base import FiniteWorld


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
    *KNOWN_MODEL,
)}

#: The project's best mapping-free condition, of which ``mapping-free`` is an alias (issue
#: 14). Round 3's rule: among the mapping-free conditions that ``oracle-state`` is the
#: yardstick of (the same schedule, hand-over and units with the true state), the one with the
#: highest mean over the two case studies of its jumpstart's ratio to ``oracle-state``'s, on
#: development seed 0 (``fconcepts compare all --runs 500``): localisation-commit-start 0.947
#: and 0.707 (mean 0.827), localisation-commit 0.947 and 0.688 (0.818), localisation-sparse
#: 0.955 and 0.154, localisation 0.954 and 0.226 (docs/identification.md, round 3).
#: (localisation-commit-explore, 0.947 and 0.693, has another hand-over than oracle-state's;
#: localisation-commit-short's yardstick is oracle-state-short: 0.940 and 0.544 of
#: oracle-state's.) Round 2 chose localisation; round 3 first localisation-commit, then, the
#: start-state prior added, localisation-commit-start. (localisation-commit-lazy, the same
#: with the resting filter, gives 0.947 and 0.707 on 200 development runs against the alias's
#: 0.947 and 0.709: the alias stays.) With the pruning share swept (200 development runs of
#: each case), localisation-commit-tight (localisation-commit-start pruning at 0.3 of the
#: uniform share, not 0.1) gives 0.947 and 0.740 (mean 0.844) against 0.947 and 0.709
#: (0.828), and was the alias. Smoothing its soft counts at each episode's end,
#: localisation-commit-smooth gives 0.948 and 0.767 (mean 0.857) on the same runs, and was
#: the alias (its taxi final performance is worse: -6.2 against -1.7). Taking the posterior's
#: mode as each hypothesis instead of a draw, localisation-commit-mode gives 0.954 and 0.818
#: (mean 0.886) on the same 200 runs of each case, and is now the alias (its taxi final
#: performance worse again, -8.1 against -6.2; the grid world's better, -0.0 against -0.7).
#: (localisation-commit-fast, the same with the resting filter and without smoothing, gives
#: 0.951 and 0.773, mean 0.862, on the same runs at about 2.5 times the alias's taxi speed:
#: the alias stays.)
#: (localisation-commit-budget, stop 29, the largest jumpstart found at no less than 0.275 of
#: none's taxi steps per second: 0.955 and 0.691, mean 0.823, at 0.277 of none's taxi speed
#: against the alias's 0.082, on the same runs; round 3's rule looks at the jumpstart only,
#: so the alias stays: docs/identification.md, "The speed budget".)
MAPPING_FREE = "localisation-commit-mode"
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
         "localisation-commit-start", "localisation-commit-lazy", "localisation-commit-tight",
         "localisation-commit-smooth", "localisation-commit-mode",
         "localisation-commit-mode-lazy", "localisation-commit-fast", "mapping-free"),
        "development root seed 0 (200 taxi runs) among 300, 1000, 3000, 1e4, 1e5 and 1e6"),
    "tight_prune": (("localisation-commit-tight", "localisation-commit-smooth",
                     "localisation-commit-mode", "localisation-commit-mode-lazy",
                     "localisation-commit-fast", "localisation-commit-budget", "mapping-free"),
                    "development root seed 0 (200 runs of each case) among 0.1, 0.2, 0.3, 0.5, "
                    "0.7 and 1"),
    **{param: (("localisation-commit-budget",),
                "development root seed 0 (200 runs of each case), with the other two, among c0 "
                "1000, 2000, 3000 and 1e4, eps 0.05 and 0.03 and expand 0.7, 0.8 and 0.9: the "
                "largest mean jumpstart ratio at no less than 0.275 of none's taxi speed")
       for param in ("budget_c0", "budget_eps", "budget_expand")},
    "short_advice": (("localisation-short", "oracle-state-short", "localisation-commit-short"),
                     "development root seed 0 (200 runs) among 5, 8, 10 and H"),
}


#: The controls: conditions that change what the target does without carrying the source's
#: knowledge of the task (``shuffled`` keeps the hierarchy's shape with its values permuted;
#: the exploration-only controls change only how the target explores).
CONTROLS = ("shuffled", "optimistic", "count-bonus")
#: The groups of :func:`group`, in the order the figures and tables show them.
GROUPS = ("baseline", "mapping-free", "known-mapping", "control")


def not_applicable(names, world: FiniteWorld) -> dict[str, str]:
    """The conditions of ``names`` that cannot run on ``world``, with the reason of each
    (``Condition.applies``): the protocol leaves them out and reports them "n/a"."""
    out = {}
    for name in names:
        applies = CONDITIONS[name].applies if name in CONDITIONS else None
        why = None if applies is None else applies(world)
        if why is not None:
            out[name] = why
    return out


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
