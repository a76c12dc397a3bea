"""From Gymnasium to a finite world: any env with a tabular model ``P``.

Gymnasium's toy-text envs (``Taxi-v4``, ``FrozenLake-v1``, ``CliffWalking-v1``, ...) expose
their dynamics as ``env.unwrapped.P[s][a] = [(p, s', r, terminated), ...]``. This module turns
such a table into a :class:`~fconcepts.worlds.base.FiniteWorld`, stochastic entries included, so
that the method can run on them. ``FiniteWorld.from_gymnasium`` is this module's
:func:`world_from_gymnasium`.

Success. ``P`` says when an episode ends (``terminated``), not whether it ended well, so the
world's success predicate (``FiniteWorld.success``) comes from a documented default rule,
:func:`largest_terminal_reward`: a terminal transition succeeds when its reward is the largest
reward of any terminal transition of the table. It reads Gymnasium's toy-text tables right:
FrozenLake-v1's goal pays 1 and its holes 0 (the goal succeeds, a hole fails); CliffWalking-v1
ends only at its goal, with the step's -1 (its cliff sends the agent back to the start without
ending the episode); Taxi-v4 ends only with the delivery's +20. A rule on the sign of the
reward would miss CliffWalking's goal. ``success="terminal"`` keeps the old meaning (any
terminal state); any other predicate is set on the world afterwards
(``world.with_goal(states, rule)``, ``world.with_success(flags, rule)``).
"""

from __future__ import annotations

import logging

import gymnasium as gym
import numpy as np

from fconcepts.errors import require
from fconcepts.worlds.base import FiniteWorld

__all__ = ["SUCCESS_RULES", "largest_terminal_reward", "world_from_gymnasium"]

log = logging.getLogger(__name__)

_START_ATTRIBUTES = ("initial_state_distrib", "isd")
#: The success rules of :func:`world_from_gymnasium`: the default, and any terminal state.
SUCCESS_RULES = ("largest-reward", "terminal")
_SHOWN_REWARDS = 6  # terminal reward values a rule's description lists


def world_from_gymnasium(env: gym.Env, name: str | None = None, n_resets: int = 2000,
                         seed: int = 0, success: str = "largest-reward") -> FiniteWorld:
    """Turn a Gymnasium env with a transition table ``P`` into a :class:`FiniteWorld`.

    Parameters
    ----------
    env : gymnasium.Env
        The env (wrappers are looked through with ``env.unwrapped``). Its observation and
        action spaces must be ``Discrete`` starting at 0, and ``env.unwrapped.P[s][a]`` must
        list the outcomes ``(probability, next_state, reward, terminated)`` of every pair.
    name : str, optional
        The world's name; the env's id (or class name) by default.
    n_resets : int
        Only used when the env has no ``initial_state_distrib`` or ``isd`` attribute: the start
        distribution is then estimated from this many seeded resets (an estimate, logged).
    seed : int
        First seed of those resets (seeds ``seed .. seed + n_resets - 1``).
    success : {"largest-reward", "terminal"}
        The world's success predicate: a terminal transition with the table's largest
        terminal reward (:func:`largest_terminal_reward`, the default), or none (any terminal
        state counts). Another predicate: ``world.with_goal(...)`` on the result.

    Returns
    -------
    FiniteWorld
        Outcome lists copied as they are (duplicate entries are kept, not merged).
    """
    require(success in SUCCESS_RULES,
            f"success must be one of {', '.join(SUCCESS_RULES)}, got {success!r}")
    base = env.unwrapped
    obs_space, act_space = base.observation_space, base.action_space
    require(isinstance(obs_space, gym.spaces.Discrete) and int(obs_space.start) == 0,
            f"env observation space must be Discrete starting at 0, got {obs_space}")
    require(isinstance(act_space, gym.spaces.Discrete) and int(act_space.start) == 0,
            f"env action space must be Discrete starting at 0, got {act_space}")
    table = getattr(base, "P", None)
    require(table is not None, f"env {type(base).__name__} has no transition table P; only "
                               "tabular envs (e.g. Taxi-v4, FrozenLake-v1) can become a world")
    S, m = int(obs_space.n), int(act_space.n)
    require(len(table) == S, f"env P lists {len(table)} states, its observation space {S}")
    outcomes = []
    for s in range(S):
        row = table[s]
        require(len(row) == m, f"env P[{s}] lists {len(row)} actions, its action space {m}")
        outcomes.append([[(float(p), int(s2), float(r), bool(t)) for p, s2, r, t in row[a]]
                         for a in range(m)])
    start = _start_distribution(env, S, n_resets, seed)
    if name is None:
        spec = getattr(env, "spec", None) or getattr(base, "spec", None)
        name = spec.id if spec is not None else type(base).__name__
    world = FiniteWorld.from_outcomes(outcomes, start, name=name)
    return largest_terminal_reward(world) if success == "largest-reward" else world


def largest_terminal_reward(world: FiniteWorld) -> FiniteWorld:
    """``world`` with Gymnasium's default success rule: a terminal outcome succeeds when its
    reward is the largest reward of any terminal outcome of the world.

    Where every terminal outcome pays the same (CliffWalking-v1, Taxi-v4) every ending is a
    success, as before the rule; where none ends an episode, none succeeds. Its
    ``success_rule`` names the reward and the terminal rewards it was chosen from.
    """
    rewards = np.unique(world.reward[world.terminal])
    if rewards.size == 0:
        return world.with_success(np.zeros(world.n_outcomes, bool),
                                  "none (no transition of this world ends an episode)")
    best = rewards[-1]
    shown = ", ".join(f"{r:g}" for r in rewards[:_SHOWN_REWARDS])
    if rewards.size > _SHOWN_REWARDS:
        shown += f" and {rewards.size - _SHOWN_REWARDS} more"
    rule = (f"a terminal transition with the largest terminal reward, {best:g} (the Gymnasium "
            f"default rule; terminal rewards: {shown})")
    return world.with_success(world.terminal & (world.reward == best), rule)


def _start_distribution(env: gym.Env, n_states: int, n_resets: int, seed: int) -> np.ndarray:
    """The env's start distribution, shape (S,): its attribute, else estimated by resets."""
    base = env.unwrapped
    for attr in _START_ATTRIBUTES:
        value = getattr(base, attr, None)
        if value is not None:
            start = np.asarray(value, dtype=np.float64).reshape(-1)
            require(start.shape == (n_states,),
                    f"env {attr} must have shape ({n_states},), got {start.shape}")
            return start / start.sum()
    require(n_resets >= 1, f"n_resets must be at least 1, got {n_resets}")
    counts = np.zeros(n_states)
    for k in range(n_resets):
        obs, _ = env.reset(seed=seed + k)
        counts[int(obs)] += 1
    log.info("start distribution of %s estimated from %d resets (%d start states seen)",
             type(base).__name__, n_resets, int(np.count_nonzero(counts)))
    return counts / counts.sum()
