"""From Gymnasium to a finite world: any env with a tabular model ``P``.

Gymnasium's toy-text envs (``Taxi-v4``, ``FrozenLake-v1``, ``CliffWalking-v1``, ...) expose
their dynamics as ``env.unwrapped.P[s][a] = [(p, s', r, terminated), ...]``. This module turns
such a table into a :class:`~fconcepts.worlds.base.FiniteWorld`, stochastic entries included, so
that the method can run on them. ``FiniteWorld.from_gymnasium`` is this module's
:func:`world_from_gymnasium`.
"""

from __future__ import annotations

import logging

import gymnasium as gym
import numpy as np

from fconcepts.errors import require
from fconcepts.worlds.base import FiniteWorld

__all__ = ["world_from_gymnasium"]

log = logging.getLogger(__name__)

_START_ATTRIBUTES = ("initial_state_distrib", "isd")


def world_from_gymnasium(env: gym.Env, name: str | None = None, n_resets: int = 2000,
                         seed: int = 0) -> FiniteWorld:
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

    Returns
    -------
    FiniteWorld
        Outcome lists copied as they are (duplicate entries are kept, not merged).
    """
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
    return FiniteWorld.from_outcomes(outcomes, start, name=name)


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
