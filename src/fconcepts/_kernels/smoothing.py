"""Smoothing for the sparse localisation filter (issue 14): at an episode's end, a backward
pass over its filtered steps corrects the soft counts they recorded from the filtered
posterior to the smoothed one, so that what a later step reveals (the taxi's pickup or
dropoff, which tells the passenger and the destination) reaches the ids visited before it.

Along the episode the filter recorded, at each step ``t``, ``belief(s_t, x) += f_t(x)`` for
its tracked states (:mod:`fconcepts._kernels.sparse_filter`), and the kept list is kept here
(:class:`~fconcepts._kernels.bundles.Trail`) with each state's emission factor ``e_t(x) =
E(x, s_t)`` at that time. Backwards, from ``beta_T = 1``:

    beta_t(x) = sum_{o of (x, a_{t+1}) of the class c_{t+1}} p_o e_{t+1}(x'_o) beta_{t+1}(x'_o)

over the successors tracked at ``t + 1`` (a pruned one counts 0: the filter judged it
negligible), then scaled so that ``sum_x f_t(x) beta_t(x) = sum_x f_t(x)``: the smoothed
tracked part ``g_t = f_t beta_t`` keeps the filtered tracked mass, and the floor's counts
stay as recorded. The counts are corrected, ``belief(s_t, x) += g_t(x) - f_t(x)`` (at least
0), from the last step back. The chain breaks (``beta_t = 1``, no correction at ``t``) at the
episode's start, where the resting filter resumes, where the belief fell back to the prior,
and where no tracked successor explains the step (``sum_x f_t beta_t = 0``). A step with
one tracked state keeps its counts and passes ``beta_t = 1`` on (the scaling makes it so).

The filter's own belief along the episode is unchanged (it read the counts as they were);
smoothing changes the counts that later episodes read. The plain Python version it is tested
against is :meth:`fconcepts.reference_sparse.SparseFilter.finish`.
"""

import numba as nb
import numpy as np

from fconcepts._kernels.bundles import Trail
from fconcepts._kernels.identification import REWARD_TOL
from fconcepts._kernels.sparse_filter import uidx


@nb.njit(cache=True)
def trail_new(n_steps, n_x, smooth):
    """An empty trail for episodes of up to ``n_steps`` filtered steps over ``n_x`` source
    states (no room without ``smooth``)."""
    T = n_steps + 1 if smooth else 0
    K = 8 * n_x if smooth else 0
    X = n_x if smooth else 0
    return Trail(np.zeros(T, np.int64), np.zeros(T, np.int64), np.zeros(T, np.int64),
                 np.zeros(T + 1, np.int64), np.zeros(K, np.int64), np.zeros(K), np.zeros(K),
                 np.zeros(K), np.zeros(X), np.zeros(2, np.int64))


@nb.njit(cache=True, _nrt=False)
def trail_full(tr, n_x):
    """Whether a list of up to ``n_x`` more entries might not fit in the trail (a check
    without reference counting, for the learner's loop)."""
    return tr.n[1] + n_x > tr.x.shape[0]


@nb.njit(cache=True)
def trail_room(tr, n_x):
    """A copy of ``tr`` with room for at least a list of ``n_x`` more entries (twice what
    it holds then)."""
    k = tr.n[1]
    K = 2 * (k + n_x)
    x, w, e, b = np.zeros(K, np.int64), np.zeros(K), np.zeros(K), np.zeros(K)
    x[:k], w[:k], e[:k] = tr.x[:k], tr.w[:k], tr.e[:k]
    return Trail(tr.s, tr.a, tr.c, tr.off, x, w, e, b, tr.g, tr.n)


@nb.njit(cache=True, _nrt=False)
def trail_push(tr, sb, s, a, c):
    """Step ``t = tr.n[0]``: id ``s`` reached by action ``a`` with reward class ``c`` (-1:
    the chain breaks), the filter's kept list ``sb`` as recorded (room checked by
    :func:`trail_room`)."""
    t, k = tr.n[0], tr.n[1]
    tr.s[uidx(t)] = s
    tr.a[uidx(t)] = a
    tr.c[uidx(t)] = c
    tr.off[uidx(t)] = k
    for i in range(sb.n[0]):
        tr.x[uidx(k)] = sb.x[i]
        tr.w[uidx(k)] = sb.w[i]
        tr.e[uidx(k)] = sb.e[i]
        k += 1
    tr.off[uidx(t) + uidx(1)] = k
    tr.n[0] = t + 1
    tr.n[1] = k


@nb.njit(cache=True, _nrt=False)
def _final_message(tr, t, m, a, r, ident):
    """``beta_T(x)``, the likelihood that action ``a`` from ``x`` ends the episode with
    reward ``r`` (the source's final outcomes of ``(x, a)`` with that reward), for the tracked
    states of the last step ``t``; whether any is above 0."""
    off, p, nxt, rew = ident.mod_off, ident.mod_p, ident.mod_next, ident.mod_r
    any_ = False
    for k in range(tr.off[uidx(t)], tr.off[uidx(t) + uidx(1)]):
        row = uidx(tr.x[uidx(k)] * m + a)
        v = 0.0
        for o in range(off[row], off[row + uidx(1)]):
            if nxt[uidx(o)] < 0 and abs(rew[uidx(o)] - r) <= REWARD_TOL:
                v += p[uidx(o)]
        tr.b[uidx(k)] = v
        if v > 0.0:
            any_ = True
    return any_


@nb.njit(cache=True, _nrt=False, inline="always")
def _rescale(tr, lo, hi):
    """Scale step ``t``'s messages ``tr.b[lo:hi]`` so that ``sum w b = sum w`` (the tracked
    mass kept); whether they explain the step at all (``sum w b > 0``, finite)."""
    num = 0.0
    den = 0.0
    for k in range(lo, hi):
        num += tr.w[uidx(k)]
        den += tr.w[uidx(k)] * tr.b[uidx(k)]
    if not (den > 0.0 and np.isfinite(den)):
        return False
    scale = num / den
    for k in range(lo, hi):
        tr.b[uidx(k)] *= scale
    return True


@nb.njit(cache=True, _nrt=False)
def trail_smooth(tr, m, sm, ident, done, a, r):
    """The backward pass over the trail and the counts' corrections (see the module's
    docstring); empties the trail. ``sm`` is the filter's
    :class:`~fconcepts._kernels.sparse_filter.SparseModel`; when the episode ended (``done``)
    by action ``a`` with reward ``r`` from the trail's last step, the last message is the
    likelihood of that end."""
    T = tr.n[0]
    belief, smax = sm.belief, sm.smax
    off, nxt, p = sm.cls_off, sm.cls_next, sm.cls_p
    n_x = sm.prior.shape[0]
    g = tr.g
    for t in range(T - 1, -1, -1):
        lo, hi = tr.off[uidx(t)], tr.off[uidx(t) + uidx(1)]
        chained = False
        if hi - lo == 1:  # one tracked state: its smoothed mass is its filtered one
            tr.b[uidx(lo)] = 1.0
            continue
        if t == T - 1 and done and _final_message(tr, t, m, a, r, ident):
            chained = _rescale(tr, lo, hi)
        elif t < T - 1 and tr.c[uidx(t) + uidx(1)] >= 0:
            lo1, hi1 = tr.off[uidx(t) + uidx(1)], tr.off[uidx(t) + uidx(2)]
            for k in range(lo1, hi1):  # e_{t+1} beta_{t+1} on the tracked successors
                g[uidx(tr.x[uidx(k)])] = tr.e[uidx(k)] * tr.b[uidx(k)]
            base = (tr.c[uidx(t) + uidx(1)] * m + tr.a[uidx(t) + uidx(1)]) * n_x
            for k in range(lo, hi):
                row = uidx(base + tr.x[uidx(k)])
                v = 0.0
                for o in range(off[row], off[row + uidx(1)]):
                    v += p[uidx(o)] * g[uidx(nxt[uidx(o)])]
                tr.b[uidx(k)] = v
            for k in range(lo1, hi1):
                g[uidx(tr.x[uidx(k)])] = 0.0
            chained = _rescale(tr, lo, hi)
        if not chained:  # the chain starts again here: no correction at t
            for k in range(lo, hi):
                tr.b[uidx(k)] = 1.0
            continue
        s = uidx(tr.s[uidx(t)])
        for k in range(lo, hi):
            x = uidx(tr.x[uidx(k)])
            c = belief[s, x] + (tr.w[uidx(k)] * tr.b[uidx(k)] - tr.w[uidx(k)])
            if c < 0.0:
                c = 0.0
            belief[s, x] = c
            if c > smax[s]:
                smax[s] = c
    tr.n[0] = 0
    tr.n[1] = 0
