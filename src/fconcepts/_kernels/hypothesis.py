"""Hypotheses from the sparse localisation filter's belief (issue 14): a source state drawn
from it (posterior sampling), the committed hypothesis (drawn, or the posterior's mode) and
how it is carried through a step, by the filter or, while the filter rests, by the source's
model alone. The belief itself is :mod:`fconcepts._kernels.sparse_filter`'s; the plain Python
version these are tested against is :class:`fconcepts.reference_sparse.SparseFilter`.
"""

import numba as nb

from fconcepts._kernels.sparse_filter import _reward_class


@nb.njit(cache=True, _nrt=False)
def _prior_draw(ident, t):
    """The first source state whose cumulative prior weight exceeds ``t`` in [0, 1) (binary
    search of ``ident.prior_cdf``); if rounding leaves ``t`` beyond it, the last with weight."""
    cdf = ident.prior_cdf
    lo, hi = 0, cdf.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] > t:
            hi = mid
        else:
            lo = mid + 1
    x = min(lo, cdf.shape[0] - 1)
    while ident.prior[x] <= 0.0 and x > 0:
        x -= 1
    return x


@nb.njit(cache=True, _nrt=False)
def sparse_pick(sb, ident, u):
    """The source state drawn from ``b`` by the uniform ``u``: the tracked states in list
    order, then the floor, drawn from the prior's cumulative weights (``ident.prior_cdf``) by
    the rest of ``u``."""
    n = sb.n[0]
    acc = 0.0
    for j in range(n):
        acc += sb.w[j]
        if u < acc:
            return sb.x[j]
    lam = sb.lam[0]
    if lam > 0.0 or n == 0:
        return _prior_draw(ident, (u - acc) / lam if lam > 0.0 else u)
    return sb.x[n - 1]  # rounding left u beyond the total: the last tracked state


@nb.njit(cache=True, _nrt=False)
def sparse_hypothesis(sb, ident, u):
    """A committed hypothesis: drawn from ``b`` by the uniform ``u`` (:func:`sparse_pick`),
    or with ``ident.commit_mode`` the posterior's mode among the tracked states (the first of
    equal ones; the draw when none is tracked)."""
    n = sb.n[0]
    if not ident.commit_mode or n == 0:
        return sparse_pick(sb, ident, u)
    best = 0
    for j in range(1, n):
        if sb.w[j] > sb.w[best]:
            best = j
    return sb.x[best]


@nb.njit(cache=True, _nrt=False)
def sparse_sample(sb, ident, out, u):
    """``out = src_q[x]`` for the source state ``x`` drawn from ``b`` by the uniform ``u``
    (:func:`sparse_pick`)."""
    x = sparse_pick(sb, ident, u)
    src_q = ident.src_q
    for i in range(out.shape[0]):
        out[i] = src_q[x, i]


@nb.njit(cache=True, _nrt=False)
def sparse_follow(h, a, r, m, sb, sm):
    """A committed hypothesis carried through a step: among the successors of source state
    ``h`` under action ``a`` with reward ``r`` in the source's model, the one the filter now
    believes most (the first of equal ones, in the model's order); -1 when the filter has
    ruled every one of them out (none is tracked: pruned or never predicted), or ``h`` is
    the floor's draw of a state the model gives no such successor."""
    c = _reward_class(sm.rew, r)
    if c < 0 or h < 0:
        return -1
    off, nxt = sm.cls_off, sm.cls_next
    row = (c * m + a) * sm.prior.shape[0] + h
    best, best_w = -1, 0.0
    for o in range(off[row], off[row + 1]):
        j = sb.mark[nxt[o]]
        if j >= 0 and sb.w[j] > best_w:
            best, best_w = nxt[o], sb.w[j]
    return best


@nb.njit(cache=True, _nrt=False)
def sparse_commit_values(h, ident, out):
    """``out = src_q[h]``: the values of the committed hypothesis."""
    for i in range(out.shape[0]):
        out[i] = ident.src_q[h, i]


@nb.njit(cache=True, _nrt=False)
def sparse_carry(h, a, r, m, sm):
    """The committed hypothesis ``h`` carried through a step while the filter rests: its
    successor under action ``a`` with reward ``r`` that the source's model makes most
    probable (the first of equal ones, in the model's order); -1 when the model gives it no
    such successor, or ``h`` is -1."""
    c = _reward_class(sm.rew, r)
    if c < 0 or h < 0:
        return -1
    off, nxt, p = sm.cls_off, sm.cls_next, sm.cls_p
    row = (c * m + a) * sm.prior.shape[0] + h
    best, best_p = -1, 0.0
    for o in range(off[row], off[row + 1]):
        if p[o] > best_p:
            best, best_p = nxt[o], p[o]
    return best
