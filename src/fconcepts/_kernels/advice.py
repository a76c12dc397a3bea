"""The advice of a source hierarchy (SPEC 7 step 3) and the hand-over when it ends.

Called from :func:`fconcepts._kernels.learning.run_episodes`; the hierarchy and its schedule
come in an :class:`fconcepts._kernels.bundles.Advice` bundle (``advice``), the learner's tables
in :class:`~fconcepts._kernels.bundles.Tables`, the identification (issue 7) in
:class:`~fconcepts._kernels.bundles.IdentInputs` and
:class:`~fconcepts._kernels.bundles.IdentState`, scratch space in
:class:`~fconcepts._kernels.bundles.Scratch`.
"""

import numba as nb
import numpy as np

from fconcepts._kernels.identification import (
    IDENT_LOCALISE,
    IDENT_SIGNATURE,
    belief_values,
    signature_concept,
)
from fconcepts._kernels.sparse_filter import sparse_values

# Advice.level_mode: which hierarchy level advises a state visited M < H times
LEVEL_PAPER = 0  # level H - M (SPEC 7 step 3)
LEVEL_FLAT = 1  # always level 1

# Advice.query_mode: whose functional point looks up the nearest concept
QUERY_OWN = 0  # the target's own point of its state (the paper)
QUERY_GIVEN = 1  # a point given per *world* state (diagnostic oracle-query)

# Advice.handover: what happens to Q(s) when the advice of s ends (M reaches the advice length)
HANDOVER_OFF = 0  # nothing: "the concepts only choose actions" (the paper)
HANDOVER_SEED = 1  # Q(s) overwritten with the advised values
HANDOVER_EXPLORE = 2  # untried actions of s raised to the best tried value (optimistic)
HANDOVER_UNTRIED = 3  # untried actions of s set to their advised values


# Each level's block in Advice.centers is this many columns wide or a multiple of it, so that
# the lookup's vector loops run over whole blocks
PAD = 8


@nb.njit(cache=True, _nrt=False, inline="always")
def _rows(centers, base, p, m, i):
    """The first ``p`` entries of action ``i``'s row of centres and of weights in the block
    at ``base`` (``base[0]``; its rows ``base[1]`` long)."""
    c = base[0] + i * base[1]
    v = base[0] + (m + i) * base[1]
    return centers[c:c + p], centers[v:v + p]


@nb.njit(cache=True, _nrt=False, inline="always")
def _sum_one(first, acc, q_row, w_row, i, base, p, centers):
    """``acc[j] (+)= t_i(j)`` for the first ``p`` columns of the block ``base`` (its start and
    its rows' length): action ``i``'s term of eq. 15 (see :func:`nearest_concept`)."""
    m = q_row.shape[0]
    qa, wa = q_row[i], w_row[i]
    ca, va = _rows(centers, base, p, m, i)
    if first:
        for j in range(p):
            d = (qa - ca[j]) * (wa * va[j])
            acc[j] = d * d
    else:
        for j in range(p):
            d = (qa - ca[j]) * (wa * va[j])
            acc[j] += d * d


@nb.njit(cache=True, _nrt=False, inline="always")
def _sum_two(first, acc, q_row, w_row, i, base, p, centers):
    """The terms of actions ``i, i + 1`` in one pass, added in action order."""
    m = q_row.shape[0]
    qa, wa, qb, wb = q_row[i], w_row[i], q_row[i + 1], w_row[i + 1]
    ca, va = _rows(centers, base, p, m, i)
    cb, vb = _rows(centers, base, p, m, i + 1)
    if first:
        for j in range(p):
            d = (qa - ca[j]) * (wa * va[j])
            e = (qb - cb[j]) * (wb * vb[j])
            acc[j] = d * d + e * e
    else:
        for j in range(p):
            d = (qa - ca[j]) * (wa * va[j])
            e = (qb - cb[j]) * (wb * vb[j])
            acc[j] = (acc[j] + d * d) + e * e


@nb.njit(cache=True, _nrt=False, inline="always")
def _sum_three(first, acc, q_row, w_row, i, base, p, centers):
    """The terms of actions ``i, i + 1, i + 2`` in one pass, added in action order."""
    m = q_row.shape[0]
    qa, wa, qb, wb = q_row[i], w_row[i], q_row[i + 1], w_row[i + 1]
    qc, wc = q_row[i + 2], w_row[i + 2]
    ca, va = _rows(centers, base, p, m, i)
    cb, vb = _rows(centers, base, p, m, i + 1)
    cc, vc = _rows(centers, base, p, m, i + 2)
    if first:
        for j in range(p):
            d = (qa - ca[j]) * (wa * va[j])
            e = (qb - cb[j]) * (wb * vb[j])
            f = (qc - cc[j]) * (wc * vc[j])
            acc[j] = (d * d + e * e) + f * f
    else:
        for j in range(p):
            d = (qa - ca[j]) * (wa * va[j])
            e = (qb - cb[j]) * (wb * vb[j])
            f = (qc - cc[j]) * (wc * vc[j])
            acc[j] = ((acc[j] + d * d) + e * e) + f * f


@nb.njit(cache=True, _nrt=False, inline="always")
def _sum_six(first, acc, q_row, w_row, i, base, p, centers):
    """The terms of actions ``i .. i + 5`` in one pass, added in action order."""
    m = q_row.shape[0]
    q0, w0, q1, w1 = q_row[i], w_row[i], q_row[i + 1], w_row[i + 1]
    q2, w2, q3, w3 = q_row[i + 2], w_row[i + 2], q_row[i + 3], w_row[i + 3]
    q4, w4, q5, w5 = q_row[i + 4], w_row[i + 4], q_row[i + 5], w_row[i + 5]
    c0, v0 = _rows(centers, base, p, m, i)
    c1, v1 = _rows(centers, base, p, m, i + 1)
    c2, v2 = _rows(centers, base, p, m, i + 2)
    c3, v3 = _rows(centers, base, p, m, i + 3)
    c4, v4 = _rows(centers, base, p, m, i + 4)
    c5, v5 = _rows(centers, base, p, m, i + 5)
    if first:
        for j in range(p):
            a = (q0 - c0[j]) * (w0 * v0[j])
            b = (q1 - c1[j]) * (w1 * v1[j])
            c = (q2 - c2[j]) * (w2 * v2[j])
            d = (q3 - c3[j]) * (w3 * v3[j])
            e = (q4 - c4[j]) * (w4 * v4[j])
            f = (q5 - c5[j]) * (w5 * v5[j])
            acc[j] = ((((a * a + b * b) + c * c) + d * d) + e * e) + f * f
    else:
        for j in range(p):
            a = (q0 - c0[j]) * (w0 * v0[j])
            b = (q1 - c1[j]) * (w1 * v1[j])
            c = (q2 - c2[j]) * (w2 * v2[j])
            d = (q3 - c3[j]) * (w3 * v3[j])
            e = (q4 - c4[j]) * (w4 * v4[j])
            f = (q5 - c5[j]) * (w5 * v5[j])
            acc[j] = (((((acc[j] + a * a) + b * b) + c * c) + d * d) + e * e) + f * f


# the bits of +inf: a sum of squares at or above it (inf, a NaN), or with the sign bit set
# (a NaN), is no number to order by its bits
_INF_BITS = np.int64(0x7FF0000000000000)


@nb.njit(cache=True, _nrt=False)
def _first_min(dist, n):
    """The first ``j < n`` whose ``dist[j]`` is the least (ties: the lowest), as the loop
    ``if dist[j] < best`` from ``best = inf`` finds it (0 when no entry is below inf).

    For the sums of squares of eq. 15 (``+0 <= x < inf``) the order of the values is that of
    their bits read as integers, so both loops below are integer min-reductions that
    vectorise: the least bits, then the first index holding them. Any other entry (a NaN, an
    infinity: no such sum arises from finite points) takes the plain loop.
    """
    bits = dist.view(np.int64)
    least = _INF_BITS
    for j in range(n):
        least = min(least, bits[j])
    if least < 0 or least >= _INF_BITS:
        best = 0
        best_d = np.inf
        for j in range(n):
            if dist[j] < best_d:
                best_d = dist[j]
                best = j
        return best
    first = n
    for j in range(n):
        first = min(first, j if bits[j] == least else n)
    return first


@nb.njit(cache=True, _nrt=False)
def nearest_concept(q_row, w_row, lo, hi, base, p, centers, dist):
    """Nearest concept among rows ``lo:hi`` (one level, its block of ``centers`` at ``base``,
    ``p`` columns wide) to the point ``q_row`` (eq. 14, 15). Ties go to the lowest row.

    Eq. 15 as ``(q_i - Q_i) * (w_i * W_i)``, squared, with the reciprocals ``w = 1 / (u + 1)``
    of the point and ``W = 1 / (U + 1)`` of the concepts computed beforehand: products, not
    divisions, in the hot loop (equal to the quotient up to rounding). A level's block holds
    its concepts' centres, one row per action, then their weights, each row ``p`` long
    (:func:`fconcepts.transfer.concept_blocks`): the squared distances of all the level's
    concepts are summed into ``dist`` (scratch, at least ``p`` entries), up to six actions
    per pass, and the loops over contiguous concepts vectorise.

    Exactly the sums of the plain loop (:func:`fconcepts.reference.nearest`): the square of
    ``(q - Q) * p`` equals that of ``|q - Q| * p`` bit for bit (rounding to nearest is
    symmetric in the sign), and a pass of several actions rounds after each addition in the
    same order as one pass per action (the first term starts the sum: ``0 + x == x``); the
    padding columns after the level's ``hi - lo`` concepts are summed, never compared.
    """
    block = (base, p)
    p = min(p, dist.shape[0])
    acc = dist[:p]
    m = q_row.shape[0]
    i = 0
    while i < m:  # passes of six actions, then three, two or one
        if m - i >= 6:
            _sum_six(i == 0, acc, q_row, w_row, i, block, p, centers)
            i += 6
        elif m - i >= 3:
            _sum_three(i == 0, acc, q_row, w_row, i, block, p, centers)
            i += 3
        elif m - i == 2:
            _sum_two(i == 0, acc, q_row, w_row, i, block, p, centers)
            i += 2
        else:
            _sum_one(i == 0, acc, q_row, w_row, i, block, p, centers)
            i += 1
    return lo + _first_min(dist, hi - lo)


@nb.njit(cache=True, _nrt=False)
def advising_concept(s, s_w, M, tables, advice, point_q, point_w, dist):
    """The concept that advises state ``s`` (world state ``s_w``) visited ``M < H`` times:
    the paper's lookup (SPEC 7 step 3). ``point_q, point_w`` (m,) and ``dist`` (at least
    one entry per concept row, and :data:`PAD`) are scratch space."""
    level = 1 if advice.level_mode == LEVEL_FLAT else advice.H - M
    if advice.query_mode == QUERY_GIVEN:
        off, blocks = advice.level_offsets, advice.block_offsets
        base = blocks[level - 1]
        p = (blocks[level] - base) // (2 * point_w.shape[0])
        for i in range(point_w.shape[0]):
            point_w[i] = 1.0 / (advice.query_u[s_w, i] + 1.0)
        return nearest_concept(advice.query_q[s_w], point_w, off[level - 1], off[level], base,
                               p, advice.centers, dist)
    return own_concept(s, tables.Q, tables.U, level, advice.level_offsets,
                       advice.block_offsets, advice.top, advice.centers, point_q, point_w, dist)


@nb.njit(cache=True, _nrt=False)
def own_concept(s, Q, U, level, level_offsets, block_offsets, top, centers, point_q, point_w,
                dist):
    """The concept of ``level`` nearest to the target's own functional point of state ``s``
    (``Q(s), U(s)``; eq. 6, 14, 15), or ``top`` when ``Q(s)`` is all zero (L = 0: no
    functional point yet; SPEC 7 step 3).

    The paper's lookup on arrays alone: the learner's hot path calls it with the arrays it
    took out of their bundles before its loop, so that a step passes no bundle (a call
    copies every field of the bundles it is given). ``point_q, point_w`` (m,) are scratch.
    """
    m = Q.shape[1]
    norm = 0.0
    for i in range(m):
        norm += Q[s, i] * Q[s, i]
    norm = np.sqrt(norm)
    if norm == 0.0:
        return top
    for i in range(m):
        point_q[i] = Q[s, i] / norm
        point_w[i] = 1.0 / (U[s, i] / norm + 1.0)  # u = U / L (eq. 6)
    base = block_offsets[level - 1]
    return nearest_concept(point_q, point_w, level_offsets[level - 1], level_offsets[level],
                           base, (block_offsets[level] - base) // (2 * m), centers, dist)


@nb.njit(cache=True, _nrt=False)
def advice_row(s, s_w, M, tables, advice, ident, state, scratch):
    """What the advice of state ``s`` (visited ``M`` times) acts on: a row of
    ``advice.action_values`` (the paper's lookup, or reward-signature's concept), or -1 when
    localising: then the values are the posterior mean of the source's values under the
    filter (``scratch.sb`` for the sparse one, else ``scratch.filt``), written into
    ``scratch.adv``. (The learner's advised steps compute the localising conditions' values
    themselves, drawn ones included; this serves the hand-over and reward-signature.)

    ``s_w`` is read only by the diagnostic ``QUERY_GIVEN``.
    """
    if ident.mode == IDENT_LOCALISE and ident.sparse and ident.truth.shape[0] == 0:
        sparse_values(scratch.sb, ident, scratch.adv)
        return -1
    if ident.mode == IDENT_LOCALISE:
        belief_values(scratch.filt, ident.src_q, scratch.adv)
        return -1
    if ident.mode == IDENT_SIGNATURE and M > 0:
        off = advice.level_offsets
        return signature_concept(s, tables.C, state, off[ident.sig_level - 1],
                                 off[ident.sig_level], ident)
    return advising_concept(s, s_w, M, tables, advice, scratch.point_q, scratch.point_w,
                            scratch.dist)


@nb.njit(cache=True, _nrt=False)
def hand_over(s, s_w, tables, advice, ident, state, scratch):
    """Rewrite ``Q(s)`` when the advice of ``s`` ends, by ``advice.handover``.

    ``HANDOVER_SEED``: every action takes its advised value. ``HANDOVER_UNTRIED``: only the
    actions never tried in ``s`` do. ``HANDOVER_EXPLORE``: the untried actions take the best
    value among the tried ones, so that the learner's own softmax tries them next (the
    optimism a zero start gives under negative rewards, restored where advice made the tried
    values positive).
    """
    Q, C = tables.Q, tables.C
    mode = advice.handover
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
    row = advice_row(s, s_w, advice.H - 1, tables, advice, ident, state, scratch)
    vals = advice.action_values[row] if row >= 0 else scratch.adv
    for i in range(m):
        if mode == HANDOVER_SEED or C[s, i] == 0:
            Q[s, i] = vals[i]
