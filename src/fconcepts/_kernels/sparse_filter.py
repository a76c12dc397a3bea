"""The sparse localisation filter (issue 14): localisation's posterior over the source's own
states kept on its support, with the uniform floor handled in closed form.

The dense filter (:mod:`fconcepts._kernels.identification`) mixes ``eps * prior`` into every
prediction, so that its posterior is never zero anywhere and every step touches every source
state. Here the posterior is a *tracked* part ``w`` on a list of source states (``sb.x[:n]``)
plus a *floor* of mass ``lam`` shaped like the prior:

    b(x) = w(x) + lam * prior(x)

- **Prediction** (action ``a``, reward ``r`` of class ``c``): the tracked part goes through the
  source's model exactly, over the outcomes of class ``c`` only; the floor is taken to stay
  prior-shaped, its mass times the likelihood of ``r`` under the prior,
  ``L(c, a) = sum_x prior(x) sum_o p_o`` (``ident.floor_like``): the one approximation of the
  filter. Then ``(1 - eps)`` of the normalised prediction and ``eps`` added to the floor, the
  dense filter's mixing.
- **Emission** of id ``s``: with the soft counts ``counts(s, x) = belief(s, x) + floor(s)
  prior(x)`` (the tracked part's counts, and the floor's counted in closed form),
  ``E(x, s) = 1 + floor(s) / c0 + belief(s, x) / (c0 prior(x))``. The floor's posterior
  ``lam prior(x) E(x, s)`` is exactly ``lam (1 + floor(s) / c0) prior(x) + lam belief(s, x) /
  c0``: a prior-shaped part and a part on the states the id has counts for, which is moved to
  the tracked list (re-finding a lost track from what the id taught) wherever it reaches the
  pruning share, its remainder staying in the floor (the floor's mass is ``lam (1 + tot(s) /
  c0)`` in all).
- **Pruning**: a tracked state below ``ident.sp_prune`` of the posterior's mass (by default
  0.1 / the prior's support size: a tenth of the uniform share) moves to the floor;
  **expansion**: when the floor holds more than ``ident.sp_expand`` of it (the track is
  lost, or an episode starts), the floor is spread back onto the prior's support as tracked
  mass, so that the model tracks it again.
- **Recording**: ``belief(s, x) += w(x)``, ``floor(s) += lam``, ``tot(s) += 1``, as the dense
  filter's ``counts(s) += b``.

- **Resting** (``lazy``, committed hypotheses only): the filter's belief is read only where
  the target is advised, so while the target is in an id whose advice has ended the filter
  rests. The committed hypothesis is then carried by the source's model alone
  (:func:`~fconcepts._kernels.hypothesis.sparse_carry`: its most probable successor of the
  reward's class), and when the target reaches an id that is still advised the filter
  resumes from it (:func:`sparse_resume`: ``1 - eps`` on the carried hypothesis, ``eps`` in
  the floor, as an episode's start). The ids whose advice has ended get no more soft counts.

So a concentrated posterior costs a few states a step, and a broad one what the dense filter
costs. Requires ``kappa = 1`` (the closed form) and the model split by reward. The plain
Python version it is tested against is :class:`fconcepts.reference_sparse.SparseFilter`.
What is drawn or committed from the belief (a source state, the committed hypothesis and its
steps) is in :mod:`fconcepts._kernels.hypothesis`.

Indices known to be non-negative (list places, source states, model rows) are unsigned
(:data:`uidx`), so that numba leaves out its code for a negative index (counted from the
end): runs with the filter about 1.3 times faster, with the same numbers
(``benchmarks/RESULTS.md``).
"""

from typing import NamedTuple

import numba as nb
import numpy as np

from fconcepts._kernels.identification import REWARD_TOL, largest_mass

uidx = np.uint64  # an index known to be >= 0, unsigned: numba emits no wraparound for it


class SparseModel(NamedTuple):
    """What the filter's steps read: the model split by reward, the floor's likelihoods, the
    prior and its support (:class:`~fconcepts._kernels.bundles.IdentInputs`), the run's soft
    counts (:class:`~fconcepts._kernels.bundles.IdentState`) and the options."""

    rew: np.ndarray
    cls_off: np.ndarray
    cls_next: np.ndarray
    cls_p: np.ndarray
    floor_like: np.ndarray
    prior: np.ndarray
    prior_sup: np.ndarray
    belief: np.ndarray
    belief_floor: np.ndarray
    belief_tot: np.ndarray
    smax: np.ndarray
    eps: float
    c0: float
    prune: float
    expand: float
    start_sup: np.ndarray
    start_p: np.ndarray
    smooth: bool


@nb.njit(cache=True)
def sparse_model(ident, state):
    """The arrays and options the filter's steps read (:class:`SparseModel`), taken out of
    the identification bundles once (a call passes every field of the bundles it is given)."""
    return SparseModel(ident.rew, ident.cls_off, ident.cls_next, ident.cls_p, ident.floor_like,
                       ident.prior, ident.prior_sup, state.belief, state.belief_floor,
                       state.belief_tot, state.smax, ident.eps, ident.c0, ident.sp_prune,
                       ident.sp_expand, ident.start_sup, ident.start_p, ident.smooth)


@nb.njit(cache=True, _nrt=False)
def sparse_clear(sb):
    """An empty belief (no tracked state, no floor)."""
    for i in range(sb.n[0]):
        sb.mark[sb.x[i]] = -1
    sb.n[0] = 0
    sb.lam[0] = 0.0


@nb.njit(cache=True, _nrt=False)
def _add(sb, x, v):
    """``w(x) += v``, appending ``x`` to the tracked list if it is not on it."""
    i = sb.mark[uidx(x)]
    if i < 0:
        i = sb.n[0]
        sb.x[uidx(i)] = x
        sb.w[uidx(i)] = 0.0
        sb.mark[uidx(x)] = i
        sb.n[0] = i + 1
    sb.w[uidx(i)] += v


@nb.njit(cache=True, _nrt=False, inline="always")
def _emission(cnt, f, base, c0, px):
    """The emission factor ``E(x, s) = 1 + f / c0 + cnt / (c0 px)`` of an id with floor
    counts ``f`` (``base = 1 + f / c0``) and tracked counts ``cnt`` on a state of prior
    ``px``; 1 where the id has no evidence on it or the state no prior."""
    if px > 0.0 and (cnt > 0.0 or f > 0.0):
        return base + cnt / (c0 * px)
    return 1.0


@nb.njit(cache=True, _nrt=False, inline="always")
def _emit_and_record(s, sb, sm):
    """Emission of id ``s`` on the belief ``(w, lam)`` (unnormalised), normalisation,
    expansion, pruning, and the soft counts of ``s`` (see the module's docstring)."""
    prior, c0 = sm.prior, sm.c0
    belief, floor, tot, smax = sm.belief, sm.belief_floor, sm.belief_tot, sm.smax
    f = floor[uidx(s)]
    base = 1.0 + f / c0
    n = sb.n[0]
    total = 0.0
    for i in range(n):
        x = uidx(sb.x[i])
        sb.w[i] *= _emission(belief[uidx(s), x], f, base, c0, prior[x])
        total += sb.w[i]
    lam = sb.lam[0]
    lost = lam * (1.0 + tot[uidx(s)] / c0)  # the floor's posterior mass, promotions included
    total += lost
    if lam > 0.0 and lam * smax[uidx(s)] / c0 >= sm.prune * total:
        cut = sm.prune * total * c0 / lam  # promote the counts that reach the share
        for x in range(prior.shape[0]):
            cnt = belief[uidx(s), x]
            if cnt >= cut and prior[x] > 0.0:
                v = lam * cnt / c0
                _add(sb, x, v)
                lost -= v
        if lost < 0.0:
            lost = 0.0
    if not (total > 0.0 and np.isfinite(total)):  # nothing finite: the prior
        sparse_clear(sb)
        lost, total = 1.0, 1.0
    n = sb.n[0]
    for i in range(n):
        sb.w[i] /= total
    lam = lost / total
    if lam > sm.expand:  # the floor holds most of the mass: track it again
        sup = sm.prior_sup
        for j in range(sup.shape[0]):
            _add(sb, sup[j], lam * prior[uidx(sup[j])])
        lam = 0.0
    # prune (in place, order kept)
    keep = 0
    n = sb.n[0]
    for i in range(n):
        x = sb.x[i]
        v = sb.w[i]
        if v < sm.prune:
            lam += v
            sb.mark[uidx(x)] = -1
        else:
            sb.x[uidx(keep)] = x
            sb.w[uidx(keep)] = v
            sb.mark[uidx(x)] = keep
            keep += 1
    sb.n[0] = keep
    sb.lam[0] = lam
    for i in range(keep):
        x = uidx(sb.x[i])
        cnt = belief[uidx(s), x]
        if sm.smooth:  # the emission factor of s on x, for the backward pass
            sb.e[i] = _emission(cnt, f, base, c0, prior[x])
        c = cnt + sb.w[i]
        belief[uidx(s), x] = c
        if c > smax[uidx(s)]:
            smax[uidx(s)] = c
    floor[uidx(s)] = f + lam
    tot[uidx(s)] += 1.0


@nb.njit(cache=True, _nrt=False)
def _reward_class(rew, r):
    """The class of reward ``r`` among the model's distinct rewards ``rew`` (the last that
    matches; they are more than twice the tolerance apart), -1 if none matches."""
    c = -1
    for k in range(rew.shape[0]):
        if abs(rew[k] - r) <= REWARD_TOL:
            c = k
    return c


@nb.njit(cache=True, _nrt=False)
def sparse_start(s, sb, sm):
    """The belief at an episode's first id ``s``: the prior (all floor), or with a start-state
    prior ``(1 - eps)`` of it on its states and ``eps`` in the floor (the filter's mixing, so
    that a start the source never had stays possible), times the emission."""
    sparse_clear(sb)
    sup = sm.start_sup
    if sup.shape[0] > 0:
        for j in range(sup.shape[0]):
            _add(sb, sup[j], (1.0 - sm.eps) * sm.start_p[j])
        sb.lam[0] = sm.eps
    else:
        sb.lam[0] = 1.0
    _emit_and_record(s, sb, sm)


@nb.njit(cache=True, _nrt=False)
def sparse_step(a, r, s2, m, sb, sm):
    """One step of the sparse filter, in place: action ``a`` (of ``m``), reward ``r``, next
    (non-final) id ``s2``. Returns the reward's class, -1 when no source state predicts it
    (the belief fell back to the prior)."""
    c = _reward_class(sm.rew, r)
    n = sb.n[0]
    nn = 0
    total = 0.0
    if c >= 0:
        off, nxt, p = sm.cls_off, sm.cls_next, sm.cls_p
        n_x = sm.prior.shape[0]
        base = (c * m + a) * n_x
        for i in range(n):
            bx = sb.w[i]
            xb = uidx(base + sb.x[i])
            for o in range(off[xb], off[xb + uidx(1)]):
                x2 = nxt[uidx(o)]
                j = sb.nmark[uidx(x2)]
                if j < 0:
                    j = nn
                    sb.nx[uidx(j)] = x2
                    sb.nw[uidx(j)] = 0.0
                    sb.nmark[uidx(x2)] = j
                    nn += 1
                v = bx * p[uidx(o)]
                sb.nw[uidx(j)] += v
                total += v
        lam = sb.lam[0] * sm.floor_like[c * m + a]
    else:
        lam = 0.0
    for i in range(n):  # the predicted list becomes the tracked one
        sb.mark[uidx(sb.x[i])] = -1
    for j in range(nn):
        x2 = sb.nx[j]
        sb.nmark[uidx(x2)] = -1
        sb.x[j] = x2
        sb.mark[uidx(x2)] = j
    sb.n[0] = nn
    z = total + lam
    eps = sm.eps
    if z > 0.0:
        for j in range(nn):
            sb.w[j] = (1.0 - eps) * sb.nw[j] / z
        sb.lam[0] = (1.0 - eps) * lam / z + eps
    else:  # no source state predicts r: the prior
        sparse_clear(sb)
        sb.lam[0] = 1.0
        c = -1
    _emit_and_record(s2, sb, sm)
    return c


@nb.njit(cache=True, _nrt=False)
def sparse_values(sb, ident, out):
    """``out[a] = sum_x b(x) src_q[x, a]``: the tracked states' terms, then the floor's
    (``lam`` times the prior mean ``ident.prior_q``)."""
    src_q = ident.src_q
    m = out.shape[0]
    for i in range(m):
        out[i] = 0.0
    for j in range(sb.n[0]):
        bx = sb.w[j]
        x = sb.x[j]
        for i in range(m):
            out[i] += bx * src_q[x, i]
    lam = sb.lam[0]
    if lam > 0.0:
        for i in range(m):
            out[i] += lam * ident.prior_q[i]


@nb.njit(cache=True, _nrt=False)
def sparse_confidence(sb, ident, src_best, buf):
    """``max_a sum_x b(x) [src_best[x] = a]`` (the gate), the floor's share from
    ``ident.prior_best``."""
    lam = sb.lam[0]
    for i in range(buf.shape[0]):
        buf[i] = lam * ident.prior_best[i]
    for j in range(sb.n[0]):
        buf[src_best[sb.x[j]]] += sb.w[j]
    return largest_mass(buf)


@nb.njit(cache=True, _nrt=False)
def sparse_resume(h, s, sb, sm):
    """The belief when the filter resumes at id ``s`` after resting: ``1 - eps`` on the
    carried hypothesis ``h`` and ``eps`` in the floor (all floor, the prior, when ``h`` is
    -1), times the emission of ``s``."""
    sparse_clear(sb)
    if h >= 0:
        _add(sb, h, 1.0 - sm.eps)
        sb.lam[0] = sm.eps
    else:
        sb.lam[0] = 1.0
    _emit_and_record(s, sb, sm)
