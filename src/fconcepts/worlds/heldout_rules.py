"""The rule that sets the held-out worlds' learning parameters (issue 14, goal 3;
:mod:`fconcepts.worlds.heldout`).

No constant is chosen by looking at any transfer condition's result; each comes from this one
rule (docs/worlds.md, "Held-out worlds"), applied by the functions below, whose outputs are
the records' numbers (a test checks it):

- **gamma** (:func:`rule_gamma`): the first of :data:`GAMMAS` (0.9, 0.95, 0.99, and
  0.999 = 1 - 1 / max_steps, the horizon of the step cap) under which the greedy policy of
  ``Q*`` (value iteration at that gamma) succeeds, from the start distribution and within
  the step cap, with a probability within :data:`TOLERANCE` (0.01) of the largest any
  policy reaches (:func:`success_probability`, :func:`best_success_probability`, both
  exact); the last if none does. CliffWalking: 0.9 (1.0 against 1.0).
  FrozenLake: 0.999 (1.000 against 1.000; 0.9 and 0.95 give 0.749, 0.99 gives 0.894: a
  smaller discount makes the optimal policy take the short way past the holes).
- **temperatures** (:func:`rule_learner`): the paper's schedule ``tau_n = exp(-n) + 1``
  unless :func:`fconcepts.cases.reward_scale_warning` warns for it at the chosen gamma (the
  docs' prescription for a user case whose rewards we must keep); then the paper's schedule
  times the largest factor that lifts the warning, ``k = max_s D(s) / NEAR_UNIFORM_SPREAD``
  (``D(s)`` the spread of the optimal action values of decision state ``s``; ``k`` rounded
  down to 3 significant digits): the lowest temperature becomes the largest spread, the least
  change of the paper's learner the check asks for. CliffWalking: no warning, the paper's.
  FrozenLake: warns (spread 0.333 against temperature 1), ``k = 0.333``. (Matching the
  paper's grid world instead, 26.8 spreads to a temperature, gives ``k = 0.0124``, under which
  the source's softmax explores too little to learn: 3 of the 53 decision states are never
  visited and its greedy success stays at 0.29-0.31 after 5,000-50,000 episodes against the
  optimal 1.0.)
- **source episodes** (:func:`rule_source_episodes`): the first of :data:`SOURCE_EPISODES`
  (5,000, 20,000, 50,000) under which the source's greedy success reaches the optimal
  policy's within :data:`TOLERANCE` on the source's own check (``experiments.train_source``,
  development seed 0), the largest if none does. CliffWalking: 5,000 (1.000 against 1.000).
  FrozenLake: none does, 50,000 (0.158, 0.982, 0.947 after 5,000, 20,000, 50,000 against
  1.000): with the paper's constant alpha 0.1 the slippery lake's values stay noisy.
- **thresholds**: the paper's grid-world list (:data:`fconcepts.worlds.gridworld.CASE`).
- alpha, K, U0, the step cap: the paper's (SPEC 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fconcepts.learning import LearnerConfig
from fconcepts.perception import decision_states
from fconcepts.worlds.base import FiniteWorld

__all__ = [
    "GAMMAS", "SOURCE_EPISODES", "TOLERANCE", "RuleOutcome", "best_success_probability",
    "greedy_policy", "rule_gamma", "rule_learner", "rule_source_episodes",
    "success_probability",
]

#: The rule's discounts, tried in order (SPEC 2's 0.9 first).
GAMMAS = (0.9, 0.95, 0.99, 0.999)
#: The rule's source episodes, tried in order.
SOURCE_EPISODES = (5_000, 20_000, 50_000)
#: How close to the best success probability the rule asks (gamma; the source's check).
TOLERANCE = 0.01


# -- the rule for the learning parameters -----------------------------------------------------

def _chosen_outcomes(world: FiniteWorld, policy: np.ndarray) -> np.ndarray:
    """The outcome indices of each state's chosen action, and their state (two arrays)."""
    m = world.n_actions
    pairs = np.arange(world.n_states) * m + np.asarray(policy, dtype=np.int64)
    lo, hi = world.offsets[pairs], world.offsets[pairs + 1]
    idx = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi, strict=True)])
    owner = np.repeat(np.arange(world.n_states), hi - lo)
    return idx, owner


def success_probability(world: FiniteWorld, policy: np.ndarray, max_steps: int = 1000) -> float:
    """The exact probability that ``policy`` succeeds (the world's predicate) within
    ``max_steps`` steps from the start distribution.

    Parameters
    ----------
    world : FiniteWorld
        The world.
    policy : ndarray of shape (S,), int
        The action of every world state.
    max_steps : int
        The step cap (an episode cut there is no success).

    Returns
    -------
    float
        ``sum_s start[s] P(success | s)``, by ``max_steps`` backward steps.
    """
    idx, owner = _chosen_outcomes(world, policy)
    prob, nxt = world.prob[idx], world.next_state[idx]
    won = world.success_outcomes[idx].astype(np.float64)
    goes_on = (~world.terminal[idx]).astype(np.float64)
    p = np.zeros(world.n_states)
    for _ in range(int(max_steps)):
        p = np.bincount(owner, weights=prob * (won + goes_on * p[nxt]), minlength=world.n_states)
    return float(world.start @ p)


def best_success_probability(world: FiniteWorld, max_steps: int = 1000) -> float:
    """The largest probability any policy has of succeeding within ``max_steps`` steps from
    the start distribution (value iteration on the success probability itself, exact)."""
    S, m = world.n_states, world.n_actions
    seg = np.repeat(np.arange(S * m), np.diff(world.offsets))
    won = world.success_outcomes.astype(np.float64)
    goes_on = (~world.terminal).astype(np.float64)
    v = np.zeros(S)
    for _ in range(int(max_steps)):
        q = np.bincount(seg, weights=world.prob * (won + goes_on * v[world.next_state]),
                        minlength=S * m)
        v = q.reshape(S, m).max(axis=1)
    return float(world.start @ v)


def greedy_policy(q: np.ndarray) -> np.ndarray:
    """``argmax_a q[s, a]``, ties to the lowest action (as the greedy roll-outs break them)."""
    return np.argmax(q, axis=1)


def rule_gamma(world: FiniteWorld, max_steps: int = 1000) -> tuple[float, dict[float, float],
                                                                   float]:
    """The rule's discount: the first of :data:`GAMMAS` whose optimal greedy policy succeeds
    within :data:`TOLERANCE` of the best success probability.

    Returns
    -------
    gamma : float
        The discount chosen (the last of :data:`GAMMAS` if none qualifies).
    success : dict of float to float
        The optimal greedy policy's success probability at each gamma tried.
    best : float
        The best success probability of any policy.
    """
    best = best_success_probability(world, max_steps)
    success: dict[float, float] = {}
    for gamma in GAMMAS:
        success[gamma] = success_probability(world, greedy_policy(world.value_iteration(gamma)),
                                             max_steps)
        if success[gamma] >= best - TOLERANCE:
            break
    return gamma, success, best


def rule_learner(world: FiniteWorld, max_steps: int = 1000) -> LearnerConfig:
    """The rule's learner: the paper's, at :func:`rule_gamma`'s discount; when
    :func:`fconcepts.cases.reward_scale_warning` warns for the paper's temperatures, they are
    multiplied by ``k = max_s D(s) / NEAR_UNIFORM_SPREAD`` (rounded down to 3 significant
    digits), the largest factor that lifts the warning."""
    from fconcepts.reward_scale import NEAR_UNIFORM_SPREAD, reward_scale_warning

    gamma = rule_gamma(world, max_steps)[0]
    paper = LearnerConfig(gamma=gamma, max_steps=max_steps)
    if reward_scale_warning(world, paper) is None:
        return paper
    q = world.value_iteration(gamma)[decision_states(world)]
    k = _floor_3(float((q.max(axis=1) - q.min(axis=1)).max()) / NEAR_UNIFORM_SPREAD)
    return LearnerConfig(gamma=gamma, tau_scale=k, tau_min=k, max_steps=max_steps)


def _floor_3(x: float) -> float:
    """``x > 0`` rounded down to 3 significant digits."""
    digits = 2 - int(np.floor(np.log10(x)))
    return round(float(np.floor(x * 10.0**digits)) / 10.0**digits, digits)


@dataclass(frozen=True)
class RuleOutcome:
    """What :func:`rule_source_episodes` measured: per episodes tried, the source's greedy
    success and the optimal policy's, on the source's own check."""

    source_episodes: int
    greedy: dict[int, float]
    optimal: dict[int, float]


def rule_source_episodes(case: str, options: dict | None = None, seed: int = 0) -> RuleOutcome:
    """The rule's source episodes: the first of :data:`SOURCE_EPISODES` under which the
    source's greedy success (``experiments.train_source``'s check, development root seed
    ``seed``) reaches the optimal policy's within :data:`TOLERANCE` (the last if none does).

    Parameters
    ----------
    case : str
        The case, e.g. ``"fconcepts.worlds.heldout:frozenlake"`` (its learner and thresholds).
    options : dict, optional
        Its world options (the target's sensor changes nothing of the source).
    seed : int
        The protocol's root seed.
    """
    from fconcepts.experiments import ProtocolConfig, make_case, train_source

    greedy: dict[int, float] = {}
    optimal: dict[int, float] = {}
    for episodes in SOURCE_EPISODES:
        cfg = ProtocolConfig(case=case, seed=seed, source_episodes=episodes,
                             options=dict(options or {}), conditions=("none",))
        world, perceptions = make_case(cfg)
        source = train_source(cfg, world, perceptions)
        greedy[episodes] = source.greedy.success_rate
        optimal[episodes] = source.optimal.success_rate
        if greedy[episodes] >= optimal[episodes] - TOLERANCE:
            break
    return RuleOutcome(episodes, greedy, optimal)
