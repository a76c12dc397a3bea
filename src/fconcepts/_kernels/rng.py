"""xoshiro256** in numba: the explicit, resumable random stream of the learner's kernel.

The state is a ``uint64`` array of length 4 passed in and out of the kernel, so a run can be
continued and a pure-Python reference (``fconcepts.reference``) can reproduce it bit for bit.
Seeds enter through :func:`fconcepts.learning.rng_state` (a ``numpy.random.SeedSequence``).
"""

import numba as nb
import numpy as np

_U11 = np.uint64(11)
_U17 = np.uint64(17)
_SCALE = 1.0 / 9007199254740992.0  # 2**-53


@nb.njit(cache=True, inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@nb.njit(cache=True, inline="always")
def next_u64(state):
    """Advance ``state`` (uint64[4]) and return the next 64-bit output."""
    s0 = state[0]
    s1 = state[1]
    s2 = state[2]
    s3 = state[3]
    result = _rotl(s1 * np.uint64(5), 7) * np.uint64(9)
    t = s1 << _U17
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    state[0] = s0
    state[1] = s1
    state[2] = s2
    state[3] = s3
    return result


@nb.njit(cache=True, inline="always")
def uniform(state):
    """A float64 uniform on [0, 1) with 53 random bits."""
    return np.float64(next_u64(state) >> _U11) * _SCALE


@nb.njit(cache=True, inline="always")
def sample_start(start_cdf, state):
    """A start state from the cumulative start distribution (first ``k`` with ``u < cdf[k]``)."""
    return min(np.searchsorted(start_cdf, uniform(state), side="right"), start_cdf.shape[0] - 1)


@nb.njit(cache=True, inline="always")
def sample_outcome(prob, lo, hi, state):
    """An outcome index among ``lo:hi`` by their probabilities (a single outcome: no draw)."""
    if hi - lo == 1:
        return lo
    r = uniform(state)
    acc = 0.0
    for k in range(lo, hi - 1):
        acc += prob[k]
        if r < acc:
            return k
    return hi - 1
