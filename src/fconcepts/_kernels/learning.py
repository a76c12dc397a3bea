"""The learner's kernel: whole episodes of Q-learning with uncertainty (SPEC 2) and transfer
(SPEC 7), RNG included. Wrapped by :mod:`fconcepts.learning`.

It takes the named bundles of :mod:`fconcepts._kernels.bundles` (and the RNG state array),
acts in the world through :mod:`fconcepts._kernels.world`, and asks
:mod:`fconcepts._kernels.advice` for the advice of a source hierarchy. The learner's tables,
the identification state and the RNG state are updated in place, so that a run can go on.
"""

import numba as nb
import numpy as np

from fconcepts._kernels.advice import (
    HANDOVER_OFF,
    LEVEL_FLAT,
    PAD,
    QUERY_OWN,
    advice_row,
    advising_concept,
    hand_over,
    own_concept,
)
from fconcepts._kernels.bundles import Scratch, SparseBelief
from fconcepts._kernels.hypothesis import (
    sparse_carry,
    sparse_commit_values,
    sparse_follow,
    sparse_hypothesis,
    sparse_sample,
)
from fconcepts._kernels.identification import (
    IDENT_LOCALISE,
    IDENT_NONE,
    IDENT_SIGNATURE,
    belief_confidence,
    belief_sample,
    belief_values,
    filter_start,
    filter_step,
    point_belief,
)
from fconcepts._kernels.rng import uniform
from fconcepts._kernels.smoothing import (
    trail_full,
    trail_new,
    trail_push,
    trail_room,
    trail_smooth,
)
from fconcepts._kernels.sparse_filter import (
    sparse_confidence,
    sparse_model,
    sparse_resume,
    sparse_start,
    sparse_step,
    sparse_values,
)
from fconcepts._kernels.world import reset, sense, state_size, step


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


@nb.njit(cache=True, inline="always")
def _advice_ended(C, s, m, h_adv):
    """Whether the advice of id ``s`` has ended: its most-tried action has ``h_adv``
    visits or more."""
    for i in range(m):
        if C[s, i] >= h_adv:
            return True
    return False


@nb.njit(cache=True)
def _source_best(ident, gate, m):
    """The source's greedy action per source state (for the gate; empty without it)."""
    src_q = ident.src_q
    src_best = np.zeros(ident.prior.shape[0] if gate > 0.0 else 0, np.int64)
    for x in range(src_best.shape[0]):
        for i in range(1, m):
            if src_q[x, i] > src_q[x, src_best[x]]:
                src_best[x] = i
    return src_best


@nb.njit(cache=True)
def run_episodes(world, sensor, tables, params, advice, ident, state, reuse, out, rng_state):
    """Run ``params.n_episodes`` episodes of Q-learning with uncertainty, optionally with
    transfer; returns the total number of steps.

    Every parameter but the RNG state is a bundle of :mod:`fconcepts._kernels.bundles`.

    Parameters
    ----------
    world : World
        Stepped by :func:`fconcepts._kernels.world.reset` / :func:`~fconcepts._kernels.world.step`.
    sensor : Sensor
        World state -> the agent's id.
    tables : Tables
        The learner's Q, U, C and Welford accumulators, updated in place.
    params : LearnParams
        alpha, gamma, K, U0, the temperature ``tau_scale * exp(-tau_decay * n) + tau_min``
        (n from ``counter0``: episodes, or steps with ``tau_by_steps``), the step cap, the
        number of episodes and ``count_bonus`` (beta): when positive, the learner's own
        softmax (not an advised or reused step) is over ``Q(s, a) + beta / sqrt(C(s, a) + 1)``
        instead of ``Q(s, a)``, with the same single draw; the updates do not change.
    advice : Advice
        The source hierarchy (``H = 0``: no transfer) advising a state while its most-tried
        action has ``M < advice.advise_visits`` visits (SPEC 7): level ``H - M`` (or level 1,
        ``LEVEL_FLAT``), the concept nearest to the target's own point (or to a given point
        per world state, ``QUERY_GIVEN``); softmax at ``advice.tau`` (<= 0: the learner's).
        ``fade`` takes the advice only with probability ``1 - M / advise_visits``;
        ``handover`` rewrites ``Q(s)`` when the advice of ``s`` ends
        (:func:`fconcepts._kernels.advice.hand_over`).
    ident : IdentInputs
        Identification (issue 7), off with ``IDENT_NONE`` (the paper's lookup, called
        directly: the hot path). ``IDENT_SIGNATURE`` advises a visited state with the concept
        of level ``sig_level`` whose reward signature best explains the target's own rewards;
        ``IDENT_LOCALISE`` filters, along each episode, a posterior over the source's own
        states with the source's empirical model and advises with the posterior mean of
        ``src_q`` (``sample``: the values of one source state drawn from it; ``gate``: only
        when the posterior is that confident of one greedy action; ``commit``: the values of a
        committed hypothesis; ``lazy``, with it: the filter rests while the target is in an
        id whose advice has ended; ``smooth``: at each episode's end the soft counts its
        filtered steps recorded are smoothed, :mod:`fconcepts._kernels.smoothing`;
        ``commit_mode``: each hypothesis is the posterior's mode, not a draw).
        Per-level counters are indexed by ``H - M`` (at least 1) for these modes.
    state : IdentState
        The target's identification state of this run (reward sums; the localisation
        filter's soft counts), updated in place.
    reuse : Reuse
        pi-reuse (Fernandez and Veloso 2006) of a past policy over *world* states, if its
        policy has entries: each step follows it with probability psi, which starts at
        ``psi0`` every episode and is multiplied by ``upsilon`` after every step.
    out : Outputs
        Per episode: return, length, cut at ``max_steps``, steps advised, advised steps whose
        advised best action is ``optimal`` (if it has rows); per level (1..H, accumulated):
        advised steps and optimal ones; per outcome, if it has entries: outcomes drawn (the
        source's own experience, to build its model).
    rng_state : ndarray of shape (4,), uint64
        The xoshiro256** state, advanced in place.
    """
    # The arrays the loop reads are taken out of their bundles once, here: under numba's
    # reference counting, an array taken out of a tuple inside the loop costs an incref and a
    # decref every step (see fconcepts._kernels.bundles).
    Q, U, C, mean, m2 = tables.Q, tables.U, tables.C, tables.mean, tables.m2
    m = Q.shape[1]
    alpha, gamma, K, U0 = params.alpha, params.gamma, params.K, params.U0
    action_values, H, h_adv = advice.action_values, advice.H, advice.advise_visits
    flat = advice.level_mode == LEVEL_FLAT
    own_query = advice.query_mode == QUERY_OWN
    level_offsets, block_offsets, top = advice.level_offsets, advice.block_offsets, advice.top
    centers = advice.centers
    adv_tau = advice.tau
    optimal, level_advised, level_optimal = out.optimal, out.level_advised, out.level_optimal
    outcome_counts, rsum, rsq = out.outcome_counts, state.rsum, state.rsq
    reuse_policy, upsilon = reuse.policy, reuse.upsilon
    score = optimal.shape[0] > 0
    reuse_on = reuse_policy.shape[0] > 0
    count_outcomes = outcome_counts.shape[0] > 0
    start_counts = out.start_counts
    count_starts = start_counts.shape[0] > 0
    localise = ident.mode == IDENT_LOCALISE
    truth = ident.truth  # oracle-state: the true source state instead of the filter
    oracle = truth.shape[0] > 0
    signature = ident.mode == IDENT_SIGNATURE
    lookup = ident.mode == IDENT_NONE
    handover = advice.handover
    sample = localise and ident.sample
    fade = advice.fade
    gate = ident.gate if localise else 0.0
    src_best = _source_best(ident, gate, m)
    n_x = ident.prior.shape[0]
    sparse = localise and ident.sparse and not oracle  # the sparse filter (issue 14)
    n_sb = n_x if sparse else 0
    smooth = sparse and ident.smooth  # smoothing at each episode's end
    sb = SparseBelief(np.full(n_sb, -1, np.int64), np.zeros(n_sb), np.full(n_sb, -1, np.int64),
                      np.full(n_sb, -1, np.int64), np.zeros(n_sb), np.full(n_sb, -1, np.int64),
                      np.zeros(1, np.int64), np.zeros(1), np.zeros(n_sb if smooth else 0))
    trail = trail_new(params.max_steps, n_x, smooth)
    sm = sparse_model(ident, state)
    commit = sparse and ident.commit
    h = -1  # the committed hypothesis (a source state)
    lazy = commit and ident.lazy  # the resting filter
    resting = False
    n_dense = 0 if sparse else n_x
    scratch = Scratch(np.empty(m), np.empty(m), np.empty(action_values.shape[0] + PAD),
                      np.empty(m), np.empty(m), np.empty(n_dense), np.empty(n_dense), sb)
    point_q, point_w, buf, adv = scratch.point_q, scratch.point_w, scratch.buf, scratch.adv
    bonus = params.count_bonus
    bonus_vals = np.empty(m)  # count-bonus: Q(s) plus each action's bonus (this loop's only)
    dist = scratch.dist
    filt, pred = scratch.filt, scratch.pred
    src_q = ident.src_q
    xs = np.empty(state_size(world))  # the world's float state (none for tables)
    counter = params.counter0
    total_steps = 0
    for ep in range(params.n_episodes):
        s_w = reset(world, xs, rng_state)
        s = sense(sensor, s_w, xs)
        if count_starts:
            start_counts[s] += 1
        if localise:
            if oracle:
                point_belief(filt, truth[s_w])
            elif sparse:
                sparse_start(s, sb, sm)
                if smooth:
                    if trail_full(trail, n_x):
                        trail = trail_room(trail, n_x)
                    trail_push(trail, sb, s, -1, -1)
                resting = False
                if commit:
                    h = sparse_hypothesis(sb, ident, uniform(rng_state))
            else:
                filter_start(s, ident, state, filt)
        ret = 0.0
        steps = 0
        advised = 0
        good = 0
        cut = True
        psi = reuse.psi0
        tau = params.tau_scale * np.exp(-params.tau_decay * counter) + params.tau_min
        while steps < params.max_steps:
            if params.tau_by_steps:
                tau = params.tau_scale * np.exp(-params.tau_decay * counter) + params.tau_min
            # -- action selection: advice while M < h_adv, else softmax over own Q
            M = 0
            for i in range(m):
                if C[s, i] > M:
                    M = C[s, i]
            if reuse_on and uniform(rng_state) < psi:
                a = reuse_policy[s_w]  # pi-reuse: the past policy (known mapping)
            elif M < h_adv and (not fade or uniform(rng_state) * h_adv >= M) and (
                    gate <= 0.0 or (sparse_confidence(sb, ident, src_best, buf) if sparse
                                    else belief_confidence(filt, src_best, buf)) >= gate):
                if lookup and own_query:  # the paper's lookup, on arrays: the hot path
                    level = 1 if flat else H - M
                    vals = action_values[own_concept(s, Q, U, level, level_offsets,
                                                     block_offsets, top, centers, point_q,
                                                     point_w, dist)]
                elif lookup:  # oracle-query: the lookup with a given point
                    vals = action_values[advising_concept(s, s_w, M, tables, advice, point_q,
                                                          point_w, dist)]
                elif commit:
                    sparse_commit_values(h, ident, adv)
                    vals = adv
                elif sparse:
                    if sample:
                        sparse_sample(sb, ident, adv, uniform(rng_state))
                    else:
                        sparse_values(sb, ident, adv)
                    vals = adv
                elif localise:
                    if sample:
                        belief_sample(filt, src_q, adv, uniform(rng_state))
                    else:
                        belief_values(filt, src_q, adv)
                    vals = adv
                else:  # reward-signature (issue 7): the concept its rewards identify
                    vals = action_values[advice_row(s, s_w, M, tables, advice, ident, state,
                                                    scratch)]
                a = _softmax_sample(vals, adv_tau if adv_tau > 0.0 else tau, rng_state, buf)
                advised += 1
                level = 1 if flat else max(1, H - M)
                level_advised[level] += 1
                if score:
                    best = 0
                    for i in range(1, m):
                        if vals[i] > vals[best]:
                            best = i
                    if optimal[s_w, best]:
                        good += 1
                        level_optimal[level] += 1
            elif bonus > 0.0:  # count-bonus: the bonus chooses, the update stays eq. 1's
                for i in range(m):
                    bonus_vals[i] = Q[s, i] + bonus / np.sqrt(C[s, i] + 1.0)
                a = _softmax_sample(bonus_vals, tau, rng_state, buf)
            else:
                a = _softmax_sample(Q[s], tau, rng_state, buf)
            # -- world step: the world moves, the agent perceives where it went
            s2_w, r, done, k = step(world, s_w, xs, a, rng_state)
            s2 = sense(sensor, s2_w, xs)
            # -- Q-learning update (eq. 1) and uncertainty bookkeeping (eq. 5, SPEC 2)
            if done:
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
            if count_outcomes and k >= 0:  # k < 0: a stepped world's model lacks it
                outcome_counts[k] += 1
            if signature:
                rsum[s, a] += r
                rsq[s, a] += r * r
            if handover != HANDOVER_OFF and M < h_adv and n == h_adv:  # the advice of s ends
                hand_over(s, s_w, tables, advice, ident, state, scratch)
            if localise and not done:
                if oracle:
                    point_belief(filt, truth[s2_w])
                elif lazy and _advice_ended(C, s2, m, h_adv):
                    resting = True  # s2 is advised no more: the filter rests
                    h = sparse_carry(h, a, r, m, sm)
                elif sparse:
                    if resting:  # the filter resumes from the carried hypothesis
                        h = sparse_carry(h, a, r, m, sm)
                        sparse_resume(h, s2, sb, sm)
                        resting = False
                        c_r = -1  # the chain breaks (smoothing)
                    else:
                        c_r = sparse_step(a, r, s2, m, sb, sm)
                        if commit:
                            h = sparse_follow(h, a, r, m, sb, sm)
                    if smooth:
                        if trail_full(trail, n_x):
                            trail = trail_room(trail, n_x)
                        trail_push(trail, sb, s2, a, c_r)
                    if commit and (h < 0 or sb.mark[h] < 0):  # ruled out: draw again
                        h = sparse_hypothesis(sb, ident, uniform(rng_state))
                else:
                    filter_step(filt, a, r, s2, m, ident, state, pred)
            ret += r
            steps += 1
            psi *= upsilon
            if params.tau_by_steps:
                counter += 1
            if done:
                cut = False
                break
            s_w = s2_w
            s = s2
        if smooth:
            trail_smooth(trail, m, sm, ident, not cut and not resting, a, r)
        if not params.tau_by_steps:
            counter += 1
        total_steps += steps
        out.returns[ep] = ret
        out.lengths[ep] = steps
        out.cut[ep] = cut
        out.advised[ep] = advised
        out.advised_optimal[ep] = good
    return total_steps
