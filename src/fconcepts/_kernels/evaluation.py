"""Greedy roll-outs of a fixed Q table (no learning), to check a source agent's convergence."""

import numba as nb

from fconcepts._kernels.rng import sample_outcome, sample_start


@nb.njit(cache=True)
def greedy_rollouts(offsets, prob, next_state, reward, terminal, start_cdf, percept, Q,
                    n_episodes, max_steps, rng_state, out_return, out_length, out_success):
    """Follow ``argmax_a Q[percept[s], a]`` (ties: lowest action) for ``n_episodes`` episodes.

    Outputs per episode: return, length and whether a terminal state was reached.
    """
    m = Q.shape[1]
    for ep in range(n_episodes):
        s_w = sample_start(start_cdf, rng_state)
        ret = 0.0
        steps = 0
        done = False
        while steps < max_steps:
            s = percept[s_w]
            a = 0
            for i in range(1, m):
                if Q[s, i] > Q[s, a]:
                    a = i
            j = s_w * m + a
            k = sample_outcome(prob, offsets[j], offsets[j + 1], rng_state)
            ret += reward[k]
            steps += 1
            if terminal[k]:
                done = True
                break
            s_w = next_state[k]
        out_return[ep] = ret
        out_length[ep] = steps
        out_success[ep] = done
