"""The fuzzy distance of eq. 9-10 (and 14-15 for a concept and a point), jitted."""

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def fuzzy_distance(q1, u1, q2, u2):
    """``sqrt(sum_i (|q1_i - q2_i| / ((u1_i + 1) (u2_i + 1)))^2)`` for 1-d arrays (eq. 9, 10)."""
    acc = 0.0
    for i in range(q1.shape[0]):
        d = abs(q1[i] - q2[i]) / ((u1[i] + 1.0) * (u2[i] + 1.0))
        acc += d * d
    return np.sqrt(acc)
