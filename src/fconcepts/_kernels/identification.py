"""Mapping-free identification of a target state's place in the source's knowledge (issue 7).

Everything here sees only what the target perceives on a transition -- its own state id ``s``,
the action ``a``, the reward ``r``, whether the episode ended ``done`` and its next id ``s2`` --
and arrays the *source* published from its own experience, indexed by the source's anonymous
state ids ``x`` or by concept rows. No function takes a world state. Wrapped by
:mod:`fconcepts.identification` and called from :func:`fconcepts._kernels.learning.run_episodes`.

The source's empirical model is a CSR list per ``(x, a)`` (row ``x * m + a``) of outcomes with
probability ``mod_p``, next source id ``mod_next`` (-1: the episode ended) and reward ``mod_r``.
A pair the source never tried has no outcome and is uninformative. These arrays, the mode and
its options come in an :class:`fconcepts._kernels.bundles.IdentInputs` bundle (``ident``), the
target's own per-run counts in an :class:`fconcepts._kernels.bundles.IdentState` (``state``).
"""

import numba as nb
import numpy as np

# IdentInputs.mode
IDENT_NONE = 0  # the paper's lookup (SPEC 7)
IDENT_SIGNATURE = 1  # reward-signature: match the observed mean rewards per action
IDENT_LOCALISE = 2  # localisation: a posterior over the source's own states

REWARD_TOL = 1e-9  # rewards are matched exactly (the worlds' rewards are discrete)


@nb.njit(cache=True, _nrt=False)
def _emit_and_record(s, pred, prior, counts, tot, c0, kappa, filt):
    """``filt = normalise(pred * E[:, s]^kappa)``, then ``counts[s] += filt``, ``tot[s] += 1``.

    ``E[x, s] = P(x | s) / P(x)``, the id's evidence for source state ``x``, with the
    smoothed estimate ``P(x | s) = (counts[s, x] + c0 prior[x]) / (tot[s] + c0)`` from the soft
    counts of the id's past filtered visits (online EM); up to a constant
    ``E = 1 + counts[s, x] / (c0 prior[x])``. A fresh id gives no evidence (E = 1), and
    neither does a source state outside the prior's support (prior 0: a state the source's
    model leads into but the source never acted in, where the ratio is undefined).
    """
    n_x = filt.shape[0]
    total = 0.0
    for x in range(n_x):
        w = pred[x]
        if w > 0.0 and counts[s, x] > 0.0 and prior[x] > 0.0:  # no evidence outside the
            e = 1.0 + counts[s, x] / (c0 * prior[x])  # prior's support (E undefined there)
            w *= e if kappa == 1.0 else e ** kappa
        filt[x] = w
        total += w
    if total <= 0.0 or not np.isfinite(total):
        total = 0.0
        for x in range(n_x):
            filt[x] = prior[x]
            total += prior[x]
    for x in range(n_x):
        filt[x] /= total
        counts[s, x] += filt[x]
    tot[s] += 1.0


@nb.njit(cache=True, _nrt=False)
def point_belief(filt, x):
    """``filt`` = the point mass on source state ``x`` (oracle-state's belief)."""
    for i in range(filt.shape[0]):
        filt[i] = 0.0
    filt[x] = 1.0


@nb.njit(cache=True, _nrt=False)
def filter_start(s, ident, state, filt):
    """The filter at an episode's first state ``s``: ``prior * E[:, s]^kappa``, normalised
    (the soft counts ``state.belief`` and ``state.belief_tot`` of ``s`` are updated)."""
    _emit_and_record(s, ident.prior, ident.prior, state.belief, state.belief_tot, ident.c0,
                     ident.kappa, filt)


@nb.njit(cache=True, _nrt=False)
def _predict(filt, a, r, m, ident, pred):
    """``pred += sum_x filt[x] sum_o p_o [r_o = r] [x'_o = x']`` over the model's outcome
    lists; returns the total added."""
    mod_off, mod_p, mod_next, mod_r = ident.mod_off, ident.mod_p, ident.mod_next, ident.mod_r
    total = 0.0
    for x in range(filt.shape[0]):
        bx = filt[x]
        if bx <= 0.0:
            continue
        j = x * m + a
        for o in range(mod_off[j], mod_off[j + 1]):
            nx = mod_next[o]
            if nx >= 0 and abs(mod_r[o] - r) <= REWARD_TOL:
                w = bx * mod_p[o]
                pred[nx] += w
                total += w
    return total


@nb.njit(cache=True, _nrt=False)
def _predict_class(filt, a, c, m, ident, pred):
    """:func:`_predict` for a reward that matches reward class ``c`` and no other: the same
    sums, in the same order, over the outcomes of that class only (``ident.cls_*``)."""
    off, nxt, p = ident.cls_off, ident.cls_next, ident.cls_p
    n_x = filt.shape[0]
    base = (c * m + a) * n_x
    total = 0.0
    for x in range(n_x):
        bx = filt[x]
        if bx <= 0.0:
            continue
        for o in range(off[base + x], off[base + x + 1]):
            w = bx * p[o]
            pred[nxt[o]] += w
            total += w
    return total


@nb.njit(cache=True, _nrt=False)
def filter_step(filt, a, r, s2, m, ident, state, pred):
    """One step of the localisation filter, in place: the target took ``a`` (of ``m``
    actions) from the state whose filter is ``filt``, saw reward ``r`` and its (non-final)
    next id ``s2``.

    ``pred(x') = sum_x filt[x] sum_o p_o [r_o = r] [x'_o = x']`` (the source's model
    ``ident.mod_*``), normalised and mixed with the prior, ``(1 - eps) pred + eps prior``
    (sound under noise and model error; the prior alone if no source state predicts ``r``);
    then the emission of ``s2`` (:func:`_emit_and_record`). ``pred`` is scratch space.

    When ``r`` matches exactly one of the model's rewards (the rule: rewards are discrete),
    only the outcomes with that reward are read, from the model split by reward
    (``ident.rew``, ``ident.cls_*``); the sums are the same, term by term and in the same
    order, as over every outcome (:func:`_predict`), which is what runs otherwise.
    """
    prior, eps, rew = ident.prior, ident.eps, ident.rew
    n_x = filt.shape[0]
    for x in range(n_x):
        pred[x] = 0.0
    c, n_match = -1, 0
    for k in range(rew.shape[0]):
        if abs(rew[k] - r) <= REWARD_TOL:
            c, n_match = k, n_match + 1
    if rew.shape[0] == 0 or n_match > 1:
        total = _predict(filt, a, r, m, ident, pred)
    elif n_match == 1:
        total = _predict_class(filt, a, c, m, ident, pred)
    else:
        total = 0.0  # no non-final outcome of the model has this reward
    if total > 0.0:
        for x in range(n_x):
            pred[x] = (1.0 - eps) * pred[x] / total + eps * prior[x]
    else:
        for x in range(n_x):
            pred[x] = prior[x]
    _emit_and_record(s2, pred, prior, state.belief, state.belief_tot, ident.c0, ident.kappa,
                     filt)


@nb.njit(cache=True, _nrt=False)
def belief_values(b, src_q, out):
    """``out[a] = sum_x b[x] src_q[x, a]``: the posterior mean of the source's values."""
    m = out.shape[0]
    for i in range(m):
        out[i] = 0.0
    for x in range(b.shape[0]):
        bx = b[x]
        if bx <= 0.0:
            continue
        for i in range(m):
            out[i] += bx * src_q[x, i]


@nb.njit(cache=True, _nrt=False)
def largest_mass(buf):
    """The largest entry of ``buf`` (masses per action), 0 if none is positive: the gate's
    confidence once the masses are summed (dense and sparse filters alike)."""
    best = 0.0
    for i in range(buf.shape[0]):
        if buf[i] > best:
            best = buf[i]
    return best


@nb.njit(cache=True, _nrt=False)
def belief_confidence(b, src_best, buf):
    """The largest posterior mass on one action being the source's greedy action:
    ``max_a sum_x b[x] [src_best[x] = a]`` (``buf``: scratch of the number of actions)."""
    for i in range(buf.shape[0]):
        buf[i] = 0.0
    for x in range(b.shape[0]):
        if b[x] > 0.0:
            buf[src_best[x]] += b[x]
    return largest_mass(buf)


@nb.njit(cache=True, _nrt=False)
def belief_sample(b, src_q, out, u):
    """``out = src_q[x]`` for the source state ``x`` drawn from the posterior ``b`` (which
    sums to 1) by the uniform number ``u`` in [0, 1): posterior (Thompson) sampling."""
    n = b.shape[0]
    x = n - 1
    acc = 0.0
    for j in range(n):
        acc += b[j]
        if u < acc:
            x = j
            break
    while b[x] <= 0.0 and x > 0:  # rounding left u beyond the total: the last state with mass
        x -= 1
    for i in range(out.shape[0]):
        out[i] = src_q[x, i]


@nb.njit(cache=True, _nrt=False)
def signature_concept(s, C, state, lo, hi, ident):
    """The concept among rows ``lo:hi`` whose reward signature best explains the rewards the
    target saw in ``s`` (MAP under a Gaussian model; ties to the lowest row).

    For each tried action a (n = C[s, a] rewards, mean rbar, mean square rsq / n, from
    ``state.rsum, state.rsq``) the log-likelihood of concept c is ``-n/2 (log v + ((rbar -
    mu)^2 + s2) / v)`` with ``v = ident.sig_var[c, a] + ident.noise_var`` and ``s2`` the
    target's own spread; plus the log prior ``ident.sig_logprior``.
    """
    rsum, rsq = state.rsum, state.rsq
    sig_mean, sig_var, sig_logprior = ident.sig_mean, ident.sig_var, ident.sig_logprior
    noise_var = ident.noise_var
    m = C.shape[1]
    best = lo
    best_ll = -np.inf
    for c in range(lo, hi):
        ll = sig_logprior[c]
        for i in range(m):
            n = C[s, i]
            if n == 0:
                continue
            rbar = rsum[s, i] / n
            s2 = rsq[s, i] / n - rbar * rbar
            if s2 < 0.0:
                s2 = 0.0
            v = sig_var[c, i] + noise_var
            d = rbar - sig_mean[c, i]
            ll -= 0.5 * n * (np.log(v) + (d * d + s2) / v)
        if ll > best_ll:
            best_ll = ll
            best = c
    return best
