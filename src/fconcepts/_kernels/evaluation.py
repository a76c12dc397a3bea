"""Greedy roll-outs of a fixed Q table (no learning), to check a source agent's convergence
and each target run's final policy: how often it reaches the goal (the world's success
predicate), its return and length."""

import numba as nb
import numpy as np

from fconcepts._kernels.world import goal_reached, reset, sense, state_size, step


@nb.njit(cache=True)
def greedy_rollouts(world, sensor, Q, n_episodes, max_steps, rng_state, out_return, out_length,
                    out_success):
    """Follow ``argmax_a Q[sense(s), a]`` (ties: lowest action) for ``n_episodes`` episodes.

    ``world`` and ``sensor`` are :class:`fconcepts._kernels.bundles.World` and
    :class:`~fconcepts._kernels.bundles.Sensor` bundles, stepped through
    :mod:`fconcepts._kernels.world`. Outputs per episode: return, length and whether it
    succeeded: ended by a step that reached the goal (``goal_reached``, which reads
    ``World.success``: the terminal flags where the world gives no success predicate). An
    episode that ends elsewhere (a hole) or is cut at ``max_steps`` does not succeed.
    """
    m = Q.shape[1]
    xs = np.empty(state_size(world))  # the world's float state (none for tables)
    for ep in range(n_episodes):
        s_w = reset(world, xs, rng_state)
        ret = 0.0
        steps = 0
        success = False
        while steps < max_steps:
            s = sense(sensor, s_w, xs)
            a = 0
            for i in range(1, m):
                if Q[s, i] > Q[s, a]:
                    a = i
            s_w, r, end, k = step(world, s_w, xs, a, rng_state)
            ret += r
            steps += 1
            if end:
                success = goal_reached(world, s_w, xs, k)
                break
        out_return[ep] = ret
        out_length[ep] = steps
        out_success[ep] = success
