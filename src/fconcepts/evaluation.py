"""How good a fixed policy is, for measurement: greedy roll-outs of a Q table (its success
rate by the world's success predicate, its return and length; the source's convergence check
and each target run's final greedy policy), and the optimal actions of value iteration (the
advice quality). No agent reads them. The roll-outs' kernel is
:func:`fconcepts._kernels.evaluation.greedy_rollouts`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fconcepts._kernels.evaluation import greedy_rollouts
from fconcepts.learning import rng_state, sensor_bundle, world_bundle
from fconcepts.worlds.base import FiniteWorld


@dataclass
class GreedyCheck:
    """How good a greedy policy is: success rate and mean return over sampled episodes.

    ``success_rate`` is the fraction of episodes that reached the goal by the world's success
    predicate (``FiniteWorld.success_rule`` says what it is; any terminal state where the world
    gives none); an episode that ends elsewhere or is cut at the step cap is no success.
    """

    success_rate: float
    mean_return: float
    mean_length: float
    episodes: int


def greedy_check(world: FiniteWorld, percept: np.ndarray, Q: np.ndarray,
                 n_episodes: int = 2000, seed: int | np.random.SeedSequence = 0,
                 max_steps: int = 1000) -> GreedyCheck:
    """Roll out ``argmax Q`` from the start distribution (wraps the ``greedy_rollouts`` kernel);
    success is the world's success predicate (:attr:`FiniteWorld.success_outcomes`)."""
    ret = np.zeros(n_episodes)
    length = np.zeros(n_episodes, np.int64)
    ok = np.zeros(n_episodes, np.bool_)
    greedy_rollouts(world_bundle(world), sensor_bundle(percept),
                    np.ascontiguousarray(Q, dtype=np.float64), n_episodes, max_steps,
                    rng_state(seed), ret, length, ok)
    return GreedyCheck(float(ok.mean()), float(ret.mean()), float(length.mean()), n_episodes)


def optimal_actions(world: FiniteWorld, gamma: float, tol: float = 1e-6) -> np.ndarray:
    """Optimal actions of every world state by value iteration, shape (S, m) bool.

    For measurement only (advice quality); no agent ever reads it.
    """
    q = world.value_iteration(gamma)
    return q >= q.max(axis=1, keepdims=True) - tol
