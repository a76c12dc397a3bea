"""The learner's kernel: whole episodes of Q-learning with uncertainty (SPEC 2) and transfer
(SPEC 7), RNG included, over flat world arrays. Wrapped by :mod:`fconcepts.learning`.

Everything here takes and returns arrays and scalars only. The learner's tables (Q, U, C and the
Welford accumulators) are updated in place, and so is the RNG state, so that a run can go on.
"""

import numba as nb
import numpy as np

from fconcepts._kernels.identification import (
    HANDOVER_EXPLORE,
    HANDOVER_OFF,
    HANDOVER_SEED,
    IDENT_LOCALISE,
    IDENT_NONE,
    IDENT_SIGNATURE,
    P_ADVISE,
    P_C0,
    P_EPS,
    P_FADE,
    P_GATE,
    P_HANDOVER,
    P_KAPPA,
    P_NOISE,
    P_SAMPLE,
    belief_confidence,
    belief_sample,
    belief_values,
    filter_start,
    filter_step,
    signature_concept,
)
from fconcepts._kernels.rng import sample_outcome, sample_start, uniform

# level_mode: which hierarchy level advises a state visited M < H times
LEVEL_PAPER = 0  # level H - M (SPEC 7 step 3)
LEVEL_FLAT = 1  # always level 1

# query_mode: whose functional point looks up the nearest concept
QUERY_OWN = 0  # the target's own point of its state (the paper)
QUERY_GIVEN = 1  # a point given per *world* state (diagnostic oracle-query)


@nb.njit(cache=True, inline="always")
def _softmax_sample(vals, tau, rng_state, buf):
    """Draw an index with probability proportional to ``exp(vals / tau)`` (max subtracted).

    ``buf`` is scratch space of the length of ``vals``.
    """
    m = vals.shape[0]
    mx = vals[0]
    for i in range(1, m):
        if vals[i] > mx:
            mx = vals[i]
    total = 0.0
    for i in range(m):
        e = np.exp((vals[i] - mx) / tau)
        buf[i] = e
        total += e
    r = uniform(rng_state) * total
    acc = 0.0
    for i in range(m - 1):
        acc += buf[i]
        if r < acc:
            return i
    return m - 1


@nb.njit(cache=True)
def _nearest_concept(q_row, w_row, lo, hi, center_q, center_w):
    """Nearest concept among rows ``lo:hi`` to the point ``q_row`` (eq. 14, 15).

    Eq. 15 as ``|q_i - Q_i| * (w_i * W_i)`` with the reciprocals ``w = 1 / (u + 1)`` of the
    point and ``W = 1 / (U + 1)`` of the concepts computed beforehand: products, not
    divisions, in the hot loop (equal to the quotient up to rounding). Ties go to the lowest
    row.
    """
    m = q_row.shape[0]
    best = lo
    best_d = np.inf
    for c in range(lo, hi):
        acc = 0.0
        for i in range(m):
            d = abs(q_row[i] - center_q[c, i]) * (w_row[i] * center_w[c, i])
            acc += d * d
        if acc < best_d:
            best_d = acc
            best = c
    return best


@nb.njit(cache=True)
def _advising_concept(s, s_w, Q, U, H, M, level_mode, query_mode, query_q, query_u,
                      center_q, center_w, level_offsets, top, point_q, point_w):
    """The concept that advises state ``s`` (world state ``s_w``) visited ``M < H`` times.

    ``center_w = 1 / (center_u + 1)``; ``point_q, point_w`` are scratch space.
    """
    level = 1 if level_mode == LEVEL_FLAT else H - M
    lo = level_offsets[level - 1]
    hi = level_offsets[level]
    m = Q.shape[1]
    if query_mode == QUERY_GIVEN:
        for i in range(m):
            point_w[i] = 1.0 / (query_u[s_w, i] + 1.0)
        return _nearest_concept(query_q[s_w], point_w, lo, hi, center_q, center_w)
    norm = 0.0
    for i in range(m):
        norm += Q[s, i] * Q[s, i]
    norm = np.sqrt(norm)
    if norm == 0.0:
        return top  # L = 0: no functional point yet (SPEC 7 step 3)
    for i in range(m):
        point_q[i] = Q[s, i] / norm
        point_w[i] = 1.0 / (U[s, i] / norm + 1.0)  # u = U / L (eq. 6)
    return _nearest_concept(point_q, point_w, lo, hi, center_q, center_w)


@nb.njit(cache=True)
def _advice(s, s_w, Q, U, C, H, M, level_mode, query_mode, query_q, query_u, center_q, center_w,
            action_values, level_offsets, top, point_q, point_u, ident_mode, ident_par,
            sig_level, sig_mean, sig_var, sig_logprior, rsum, rsq, filt, src_q, adv, u):
    """The values the advice of state ``s`` (visited ``M < H`` times) acts on: a row of
    ``action_values`` (the paper's lookup, or reward-signature's concept) or, localising, the
    posterior mean of the source's values under the filter ``filt`` (with ``P_SAMPLE`` and
    ``u >= 0``: the values of one source state drawn from it by the uniform ``u``), written
    into ``adv``. ``s_w`` is read only by the diagnostic ``QUERY_GIVEN``."""
    if ident_mode == IDENT_LOCALISE:
        if u >= 0.0:
            belief_sample(filt, src_q, adv, u)
        else:
            belief_values(filt, src_q, adv)
        return adv
    if ident_mode == IDENT_SIGNATURE and M > 0:
        fh = signature_concept(s, C, rsum, rsq, level_offsets[sig_level - 1],
                               level_offsets[sig_level], sig_mean, sig_var, sig_logprior,
                               ident_par[P_NOISE])
        return action_values[fh]
    fh = _advising_concept(s, s_w, Q, U, H, M, level_mode, query_mode, query_q, query_u,
                           center_q, center_w, level_offsets, top, point_q, point_u)
    return action_values[fh]


@nb.njit(cache=True)
def _hand_over(mode, s, s_w, Q, U, C, H, level_mode, query_mode, query_q, query_u, center_q,
               center_w, action_values, level_offsets, top, point_q, point_u, ident_mode,
               ident_par, sig_level, sig_mean, sig_var, sig_logprior, rsum, rsq, filt, src_q,
               adv):
    """Rewrite ``Q(s)`` when the advice of ``s`` ends, by ``mode`` (a ``HANDOVER_*`` code).

    ``HANDOVER_SEED``: every action takes its advised value. ``HANDOVER_UNTRIED``: only the
    actions never tried in ``s`` do. ``HANDOVER_EXPLORE``: the untried actions take the best
    value among the tried ones, so that the learner's own softmax tries them next (the
    optimism a zero start gives under negative rewards, restored where advice made the tried
    values positive).
    """
    m = Q.shape[1]
    if mode == HANDOVER_EXPLORE:
        best = -np.inf
        for i in range(m):
            if C[s, i] > 0 and Q[s, i] > best:
                best = Q[s, i]
        for i in range(m):
            if C[s, i] == 0:
                Q[s, i] = best
        return
    vals = _advice(s, s_w, Q, U, C, H, H - 1, level_mode, query_mode, query_q, query_u,
                   center_q, center_w, action_values, level_offsets, top, point_q, point_u,
                   ident_mode, ident_par, sig_level, sig_mean, sig_var, sig_logprior, rsum, rsq,
                   filt, src_q, adv, -1.0)
    for i in range(m):
        if mode == HANDOVER_SEED or C[s, i] == 0:
            Q[s, i] = vals[i]


@nb.njit(cache=True)
def run_episodes(offsets, prob, next_state, reward, terminal, start_cdf, percept,
                 Q, U, C, mean, m2, rng_state,
                 alpha, gamma, K, U0, tau_scale, tau_decay, tau_min, tau_by_steps, counter0,
                 n_episodes, max_steps,
                 H, center_q, center_w, action_values, level_offsets, top, transfer_tau,
                 level_mode, query_mode, query_q, query_u, optimal,
                 reuse_policy, psi0, upsilon,
                 ident_mode, ident_par, sig_level, sig_mean, sig_var, sig_logprior, rsum, rsq,
                 mod_off, mod_p, mod_next, mod_r, src_q, prior, belief, belief_tot,
                 out_return, out_length, out_cut, out_advised, out_good,
                 out_level_advised, out_level_good, out_outcome_count):
    """Run ``n_episodes`` of Q-learning with uncertainty, optionally with transfer.

    World: ``offsets, prob, next_state, reward, terminal`` (flat outcome lists), ``start_cdf``
    (S_w,), the cumulative start distribution, and ``percept`` (S_w,) mapping world states to
    the agent's ids. Learner tables of
    shape (n_ids, m), updated in place: ``Q, U, C`` (int64) and the Welford accumulators ``mean,
    m2`` of the TD targets. ``counter0`` is the number of episodes (or steps, with
    ``tau_by_steps``) already done, for the temperature ``tau_scale * exp(-tau_decay * n) +
    tau_min``. With ``H >= 1`` the hierarchy arrays (``center_w = 1 / (center_u + 1)``) advise
    states visited ``M < H`` times
    (SPEC 7); ``H = 0`` turns transfer off. ``transfer_tau <= 0`` means the learner's own tau.
    ``optimal`` (S_w, m) bool, if it has rows, marks optimal actions to score advice.
    ``reuse_policy`` (S_w,), if it has entries, is a past policy over *world* states reused by
    pi-reuse (Fernandez and Veloso 2006): each step follows it with probability psi, which
    starts at ``psi0`` every episode and is multiplied by ``upsilon`` after every step.
    Per-episode outputs: return, length, cut at ``max_steps``, steps advised, advised steps
    whose advised best action is optimal; per level (index 1..H, accumulated): advised steps
    and optimal ones. Returns the total number of steps.

    Identification (issue 7; :mod:`fconcepts._kernels.identification`), off with
    ``ident_mode = IDENT_NONE``: ``IDENT_SIGNATURE`` advises a visited state with the concept
    of level ``sig_level`` whose reward signature (``sig_mean, sig_var, sig_logprior`` per
    concept row) best explains the target's own rewards (``rsum, rsq`` per (s, a), updated in
    place); ``IDENT_LOCALISE`` filters, along each episode, a posterior over the source's own
    states with the source's empirical model (``mod_off, mod_p, mod_next, mod_r``), ``prior``
    (X,) and an emission estimate of the target's ids learnt online from soft counts
    (``belief`` (n_ids, X) and the filtered visits per id ``belief_tot`` (n_ids,), in place), and
    advises with the posterior mean of ``src_q`` (X, m). ``ident_par``
    holds the floats indexed by ``P_*``. ``out_outcome_count`` (n_outcomes,), if it has
    entries, counts every outcome drawn (the source's own experience, to build its model).
    Per-level counters are indexed by ``H - M`` (at least 1) for the identification modes.
    Schedule options in ``ident_par`` (any mode): ``P_ADVISE`` advises while ``M <`` that many
    visits instead of ``H``; ``P_FADE`` takes the advice only with probability ``1 - M / n``;
    ``P_HANDOVER`` rewrites ``Q(s)`` when the advice of ``s`` ends (:func:`_hand_over`); for
    localisation, ``P_SAMPLE`` acts on one source state drawn from the filter and ``P_GATE``
    advises only when the filter is that confident of one greedy action.
    """
    m = Q.shape[1]
    score = optimal.shape[0] > 0
    reuse = reuse_policy.shape[0] > 0
    point_q = np.empty(m)
    point_u = np.empty(m)
    buf = np.empty(m)
    adv = np.empty(m)
    count_outcomes = out_outcome_count.shape[0] > 0
    localise = ident_mode == IDENT_LOCALISE
    signature = ident_mode == IDENT_SIGNATURE
    handover = HANDOVER_OFF
    if H > 0 and ident_par.shape[0] > P_HANDOVER:
        handover = int(ident_par[P_HANDOVER])
    sample = localise and ident_par.shape[0] > P_SAMPLE and ident_par[P_SAMPLE] > 0.0
    fade = H > 0 and ident_par.shape[0] > P_FADE and ident_par[P_FADE] > 0.0
    gate = 0.0
    if localise and ident_par.shape[0] > P_GATE:
        gate = ident_par[P_GATE]
    # the source's greedy action per source state, for the gate
    src_best = np.zeros(prior.shape[0] if gate > 0.0 else 0, np.int64)
    for x in range(src_best.shape[0]):
        for i in range(1, m):
            if src_q[x, i] > src_q[x, src_best[x]]:
                src_best[x] = i
    h_adv = H  # advise while M < h_adv
    if H > 0 and ident_par.shape[0] > P_ADVISE and ident_par[P_ADVISE] > 0.0:
        h_adv = int(ident_par[P_ADVISE])
    n_x = prior.shape[0]
    filt = np.empty(n_x)
    pred = np.empty(n_x)
    counter = counter0
    total_steps = 0
    for ep in range(n_episodes):
        # start state from the start distribution
        s_w = sample_start(start_cdf, rng_state)
        s = percept[s_w]
        if localise:
            filter_start(s, prior, belief, belief_tot, ident_par[P_C0], ident_par[P_KAPPA], filt)
        ret = 0.0
        steps = 0
        advised = 0
        good = 0
        cut = True
        psi = psi0
        tau = tau_scale * np.exp(-tau_decay * counter) + tau_min
        while steps < max_steps:
            if tau_by_steps:
                tau = tau_scale * np.exp(-tau_decay * counter) + tau_min
            # -- action selection: hierarchy while M < H, else softmax over own Q
            M = 0
            for i in range(m):
                if C[s, i] > M:
                    M = C[s, i]
            if reuse and uniform(rng_state) < psi:
                a = reuse_policy[s_w]  # pi-reuse: the past policy (known mapping)
            elif M < h_adv and (not fade or uniform(rng_state) * h_adv >= M) and (
                    gate <= 0.0 or belief_confidence(filt, src_best, buf) >= gate):
                if ident_mode == IDENT_NONE:  # the paper's lookup, called directly: hot path
                    vals = action_values[_advising_concept(
                        s, s_w, Q, U, H, M, level_mode, query_mode, query_q, query_u, center_q,
                        center_w, level_offsets, top, point_q, point_u)]
                else:
                    vals = _advice(s, s_w, Q, U, C, H, M, level_mode, query_mode, query_q,
                                   query_u, center_q, center_w, action_values, level_offsets,
                                   top, point_q, point_u, ident_mode, ident_par, sig_level,
                                   sig_mean, sig_var, sig_logprior, rsum, rsq, filt, src_q, adv,
                                   uniform(rng_state) if sample else -1.0)
                a = _softmax_sample(vals, transfer_tau if transfer_tau > 0.0 else tau,
                                    rng_state, buf)
                advised += 1
                level = 1 if level_mode == LEVEL_FLAT else max(1, H - M)
                out_level_advised[level] += 1
                if score:
                    best = 0
                    for i in range(1, m):
                        if vals[i] > vals[best]:
                            best = i
                    if optimal[s_w, best]:
                        good += 1
                        out_level_good[level] += 1
            else:
                a = _softmax_sample(Q[s], tau, rng_state, buf)
            # -- world step: sample an outcome of (s_w, a)
            j = s_w * m + a
            k = sample_outcome(prob, offsets[j], offsets[j + 1], rng_state)
            s2_w = next_state[k]
            r = reward[k]
            s2 = percept[s2_w]
            # -- Q-learning update (eq. 1) and uncertainty bookkeeping (eq. 5, SPEC 2)
            if terminal[k]:
                y = r
            else:
                mx = Q[s2, 0]
                for i in range(1, m):
                    if Q[s2, i] > mx:
                        mx = Q[s2, i]
                y = r + gamma * mx
            Q[s, a] = (1.0 - alpha) * Q[s, a] + alpha * y
            n = C[s, a] + 1
            C[s, a] = n
            delta = y - mean[s, a]
            mean[s, a] += delta / n
            m2[s, a] += delta * (y - mean[s, a])
            if n >= 2:
                U[s, a] = m2[s, a] / (n - 1) / (K * n + 1.0)
            else:
                U[s, a] = U0
            if count_outcomes:
                out_outcome_count[k] += 1
            if signature:
                rsum[s, a] += r
                rsq[s, a] += r * r
            if handover != HANDOVER_OFF and M < h_adv and n == h_adv:  # the advice of s ends
                _hand_over(handover, s, s_w, Q, U, C, H, level_mode, query_mode, query_q,
                           query_u, center_q, center_w, action_values, level_offsets, top,
                           point_q, point_u, ident_mode, ident_par, sig_level, sig_mean,
                           sig_var, sig_logprior, rsum, rsq, filt, src_q, adv)
            if localise and not terminal[k]:
                filter_step(filt, a, r, s2, m, mod_off, mod_p, mod_next, mod_r, prior, belief,
                            belief_tot, ident_par[P_C0], ident_par[P_KAPPA], ident_par[P_EPS],
                            pred)
            ret += r
            steps += 1
            psi *= upsilon
            if tau_by_steps:
                counter += 1
            if terminal[k]:
                cut = False
                break
            s_w = s2_w
            s = s2
        if not tau_by_steps:
            counter += 1
        total_steps += steps
        out_return[ep] = ret
        out_length[ep] = steps
        out_cut[ep] = cut
        out_advised[ep] = advised
        out_good[ep] = good
    return total_steps
