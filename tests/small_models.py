"""Small source models for the sparse filter's tests (``tests/test_sparse_filter.py``,
``tests/test_smoothing.py``): one from a list of transitions, and a hypothesis strategy of
random ones (2-6 states, 1-3 actions, 1-3 outcomes per pair, rewards -1 and -5, ends
included)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from fconcepts import identification as ident


def source_model(X, m, x, a, x2, r, count=None):
    """The source model of the transitions ``(x, a, x2, r)`` (``x2 = -1``: an end), each
    seen ``count`` times (once by default)."""
    n = len(x)
    return ident.SourceModel.from_log(np.array(x), np.array(a), np.array(x2), np.array(r, float),
                                      np.ones(n) if count is None else np.array(count, float),
                                      X, m)


@st.composite
def models(draw):
    X = draw(st.integers(2, 6))
    m = draw(st.integers(1, 3))
    rows = []
    for x in range(X):
        for a in range(m):
            for _ in range(draw(st.integers(1, 3))):
                rows.append((x, a, draw(st.integers(-1, X - 1)),
                             draw(st.sampled_from([-1.0, -5.0])), draw(st.integers(1, 4))))
    x, a, x2, r, c = (list(v) for v in zip(*rows, strict=True))
    return source_model(X, m, x, a, x2, r, c)
