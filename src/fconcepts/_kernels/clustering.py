"""BSAS and MBSAS with exact fuzzy representatives (SPEC 5; eq. 7, 9-12), jitted.

Pure kernels over arrays and scalars, wrapped by :mod:`fconcepts.clustering`. A cluster's
representative is ``<Q_FC, U_FC>``:

- centre, eq. 11: ``Q_FC,i = sum_x w_x q_x,i / (u_x,i + delta) / sum_x w_x / (u_x,i + delta)``,
  kept as two running sums per cluster, added in member order; the first is shifted by the
  founder's ``q`` (``s + sum_x a_x (q_x - s) / sum_x a_x``), so that identical members give
  their ``q`` exactly whatever the magnitude (rounding grows like n ulps of the spread);
- uncertainty, eq. 12: ``U_FC,i = sum_x w_x |q_x,i - Q_FC,i| / (u_x,i + 1) / sum_x w_x``, which
  depends on the *current* centre. Up to ``big`` members it is recomputed over the members after
  every assignment (members are a linked list in assignment order). Beyond that an exact
  incremental scheme keeps the cost per assignment near-constant (see :func:`_rebuild`);
- option ``centre_unc``: ``U_FC,i`` adds ``1 / sum_x w_x / (u_x,i + delta)``, the uncertainty of
  the eq. 11 centre (SPEC 6, ``spread+centre``);
- a cluster with one member has exactly that member's ``q`` as centre and ``U_FC = 0`` exactly
  (plus the centre term under ``centre_unc``).

Distances are those of :func:`fconcepts._kernels.distance.fuzzy_distance` (eq. 9-10, 14-15),
computed with the same operations in the same order, so they agree bit for bit.

Cost: O(n k) distances for k clusters, plus O(members) per assignment for the eq. 12 spread of a
cluster up to ``big`` members and about O(band) beyond.
"""

import numba as nb
import numpy as np

from fconcepts._kernels.distance import fuzzy_distance

DELTA = 1e-9
BIG = 128  # clusters larger than this use the incremental eq. 12
BAND = 128  # capacity of the band of members kept explicitly, per cluster and action

# Fields of the per-(big cluster, action) state of the incremental eq. 12.
_S0, _LO, _HI, _ALO, _BLO, _AHI, _BHI = 0, 1, 2, 3, 4, 5, 6


@nb.njit(cache=True)
def _nearest(q, u, x, cq, cu, n_clusters):
    """Nearest cluster to point ``x`` among the first ``n_clusters``; ties go to the lowest index.

    Returns ``(k, d)`` with ``d = fuzzy_distance(q[x], u[x], cq[k], cu[k])``, computed inline with
    the same operations. (Cutting a candidate's sum short once it exceeds the best was measured
    slower: the branch stops the divisions from pipelining.)
    """
    m = q.shape[1]
    best = -1
    best_sq = np.inf
    best_d = np.inf
    for k in range(n_clusters):
        acc = 0.0
        for i in range(m):
            d = abs(q[x, i] - cq[k, i]) / ((u[x, i] + 1.0) * (cu[k, i] + 1.0))
            acc += d * d
        if best < 0 or acc < best_sq:
            dist = np.sqrt(acc)
            if best < 0 or dist < best_d:
                best, best_sq, best_d = k, acc, dist
    return best, best_d


@nb.njit(cache=True)
def _rebuild(q, u, w, k, s, i, centre, cl, inc):
    """Reset the incremental eq. 12 state of action ``i`` of big cluster ``k`` (slot ``s``);
    ``cl`` and ``inc`` are :func:`bsas`'s cluster and incremental-state tuples.

    With the centre ``c`` fixed here as shift ``s0``, members are split by their ``q_x,i`` into a
    low part (``q <= lo``), a high part (``q >= hi``) and a band in between, ``lo <= c <= hi``,
    where ``lo`` and ``hi`` are member values chosen so that the band holds at most half of its
    capacity. For any centre ``Q`` in ``[lo, hi]``,
    ``sum_x w_x |q_x - Q| / (u_x + 1) = (Q - s0) A_lo - B_lo + B_hi - (Q - s0) A_hi + band``,
    with ``A = sum w / (u + 1)`` and ``B = sum w (q - s0) / (u + 1)`` over a part, and the band
    summed member by member. The state is rebuilt when the centre leaves ``[lo, hi]`` or the band
    is full; between rebuilds an assignment costs O(band) instead of O(members).
    """
    head, nxt = cl[6], cl[8]
    st, bids, bcnt, below, above = inc[1], inc[2], inc[3], inc[4], inc[5]
    quarter = bids.shape[2] // 4
    n_below = 0
    n_above = 0
    y = head[k]
    while y >= 0:
        v = q[y, i]
        if v <= centre:
            below[n_below] = v
            n_below += 1
        else:
            above[n_above] = v
            n_above += 1
        y = nxt[y]
    lo = -np.inf
    if n_below > quarter:
        lo = np.partition(below[:n_below], n_below - quarter)[n_below - quarter]
    hi = np.inf
    if n_above > quarter:
        hi = np.partition(above[:n_above], quarter - 1)[quarter - 1]
    alo, blo, ahi, bhi = 0.0, 0.0, 0.0, 0.0
    c = 0
    y = head[k]
    while y >= 0:
        v = q[y, i]
        wa = w[y] / (u[y, i] + 1.0)
        if v <= lo:
            alo += wa
            blo += wa * (v - centre)
        elif v >= hi:
            ahi += wa
            bhi += wa * (v - centre)
        else:
            bids[s, i, c] = y
            c += 1
        y = nxt[y]
    st[s, i, _S0], st[s, i, _LO], st[s, i, _HI] = centre, lo, hi
    st[s, i, _ALO], st[s, i, _BLO], st[s, i, _AHI], st[s, i, _BHI] = alo, blo, ahi, bhi
    bcnt[s, i] = c


@nb.njit(cache=True)
def _band_insert(q, u, w, x, s, i, st, bids, bcnt):
    """Put new member ``x`` in its part of action ``i``; ``False`` if the band is full."""
    v = q[x, i]
    wa = w[x] / (u[x, i] + 1.0)
    if v <= st[s, i, _LO]:
        st[s, i, _ALO] += wa
        st[s, i, _BLO] += wa * (v - st[s, i, _S0])
    elif v >= st[s, i, _HI]:
        st[s, i, _AHI] += wa
        st[s, i, _BHI] += wa * (v - st[s, i, _S0])
    elif bcnt[s, i] < bids.shape[2]:
        bids[s, i, bcnt[s, i]] = x
        bcnt[s, i] += 1
    else:
        return False
    return True


@nb.njit(cache=True)
def _band_spread(q, u, w, s, i, centre, st, bids, bcnt):
    """``sum_x w_x |q_x,i - centre| / (u_x,i + 1)`` from the incremental state (eq. 12)."""
    g = centre - st[s, i, _S0]
    f = (g * st[s, i, _ALO] - st[s, i, _BLO]) + (st[s, i, _BHI] - g * st[s, i, _AHI])
    for j in range(bcnt[s, i]):
        y = bids[s, i, j]
        f += w[y] * (abs(q[y, i] - centre) / (u[y, i] + 1.0))
    return max(f, 0.0)


@nb.njit(cache=True)
def _open(q, u, w, x, k, delta, centre_unc, cl):
    """Open cluster ``k`` with the single member ``x`` (centre = q_x, U_FC = 0 exactly)."""
    cq, cu, num, den, wsum, size, head, tail, nxt, shift = cl
    size[k] = 1
    head[k] = x
    tail[k] = x
    nxt[x] = -1
    wsum[k] = w[x]
    for i in range(q.shape[1]):
        num[k, i] = 0.0  # sum of a_x (q_x - shift): the founder adds nothing
        den[k, i] = w[x] / (u[x, i] + delta)
        shift[k, i] = q[x, i]
        cq[k, i] = q[x, i]
        cu[k, i] = 1.0 / den[k, i] if centre_unc else 0.0


@nb.njit(cache=True)
def _add(q, u, w, x, k, delta, centre_unc, big, cl, inc, acc):
    """Add point ``x`` to cluster ``k`` and update its representative (eq. 11, 12)."""
    cq, cu, num, den, wsum, size, head, tail, nxt, shift = cl
    slot, st, bids, bcnt, below, above, n_slots = inc
    m = q.shape[1]
    nxt[tail[k]] = x
    nxt[x] = -1
    tail[k] = x
    size[k] += 1
    wsum[k] += w[x]
    # Eq. 11: running weighted sums, then the centre.
    for i in range(m):
        num[k, i] += w[x] * (q[x, i] - shift[k, i]) / (u[x, i] + delta)
        den[k, i] += w[x] / (u[x, i] + delta)
        cq[k, i] = shift[k, i] + num[k, i] / den[k, i]
    # Eq. 12: spread around the current centre.
    s = slot[k]
    if s < 0 and size[k] > big:
        s = n_slots[0]
        n_slots[0] += 1
        slot[k] = s
        for i in range(m):
            _rebuild(q, u, w, k, s, i, cq[k, i], cl, inc)
    elif s >= 0:
        for i in range(m):
            fits = _band_insert(q, u, w, x, s, i, st, bids, bcnt)
            c = cq[k, i]
            tol = 1e-15 * abs(c)
            if not fits or c < st[s, i, _LO] - tol or c > st[s, i, _HI] + tol:
                _rebuild(q, u, w, k, s, i, c, cl, inc)
    if s >= 0:
        for i in range(m):
            acc[i] = _band_spread(q, u, w, s, i, cq[k, i], st, bids, bcnt)
    else:
        for i in range(m):
            acc[i] = 0.0
        y = head[k]
        while y >= 0:
            for i in range(m):
                acc[i] += w[y] * (abs(q[y, i] - cq[k, i]) / (u[y, i] + 1.0))
            y = nxt[y]
    for i in range(m):
        cu[k, i] = acc[i] / wsum[k]
        if centre_unc:
            cu[k, i] += 1.0 / den[k, i]


@nb.njit(cache=True)
def bsas(q, u, w, order, eps, max_clusters, two_pass, centre_unc, delta, big, band):
    """Sequential clustering of fuzzy points, BSAS or MBSAS (Theodoridis & Koutroumbas).

    Parameters
    ----------
    q, u : ndarray of shape (n, m), float64
        Point centres and uncertainties (``u >= 0``).
    w : ndarray of shape (n,), float64
        Point weights (``> 0``).
    order : ndarray of shape (n,), int64
        A permutation of ``0..n-1``: the order in which points are presented.
    eps : float
        Threshold: a point farther than ``eps`` from every cluster opens a new one (eq. 7, 13).
    max_clusters : int
        Cluster cap ``q`` of the book (``n`` for none); once reached, points join their nearest.
    two_pass : bool
        ``False``: BSAS. Each point, in order, goes to its nearest cluster (ties: lowest index)
        unless that distance exceeds ``eps`` and the cap allows, in which case it opens a cluster;
        the representative is updated after each assignment.
        ``True``: MBSAS, the book's two-pass modified BSAS. Pass 1 only decides the clusters: the
        first point opens one, and each next point opens one when its distance to every existing
        cluster exceeds ``eps`` (and the cap allows); the others are left unassigned. In pass 1 a
        cluster is its founder alone, so its representative is the founder (centre ``q``,
        ``U_FC = 0``), as in the book, where representatives change only in pass 2. Pass 2 takes
        the unassigned points in the same order and assigns each to its nearest cluster (ties:
        lowest index), updating that cluster's representative (eq. 11, 12); it opens no cluster.
    centre_unc : bool
        Add the eq. 11 centre's uncertainty ``1 / sum_x w_x / (u_x,i + delta)`` to ``U_FC``.
    delta : float
        Added to every ``u`` in eq. 11 (SPEC 5: 1e-9).
    big : int
        Clusters with more members use the incremental eq. 12 (:data:`BIG`); results agree with
        the full recomputation to rounding.
    band : int
        Capacity (>= 4) of the explicit band of the incremental scheme (:data:`BAND`).

    Returns
    -------
    labels : ndarray of shape (n,), int64
        Cluster of each point; clusters are numbered in the order they were opened.
    centers_q, centers_u : ndarray of shape (k, m), float64
        ``Q_FC`` and ``U_FC`` of each cluster.
    """
    n, m = q.shape
    labels = np.full(n, -1, dtype=np.int64)
    cl = (np.empty((n, m)), np.empty((n, m)), np.empty((n, m)), np.empty((n, m)), np.empty(n),
          np.zeros(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64),
          np.empty(n, dtype=np.int64), np.empty((n, m)))
    max_slots = n // (big + 1) + 1
    inc = (np.full(n, -1, dtype=np.int64), np.empty((max_slots, m, 7)),
           np.empty((max_slots, m, band), dtype=np.int64), np.zeros((max_slots, m), np.int64),
           np.empty(n), np.empty(n), np.zeros(1, dtype=np.int64))
    acc = np.empty(m)
    cq, cu = cl[0], cl[1]
    n_clusters = 0
    for t in range(n):
        x = order[t]
        if n_clusters == 0:
            _open(q, u, w, x, 0, delta, centre_unc, cl)
            labels[x] = 0
            n_clusters = 1
            continue
        k, d = _nearest(q, u, x, cq, cu, n_clusters)
        if d > eps and n_clusters < max_clusters:
            _open(q, u, w, x, n_clusters, delta, centre_unc, cl)
            labels[x] = n_clusters
            n_clusters += 1
        elif not two_pass:
            _add(q, u, w, x, k, delta, centre_unc, big, cl, inc, acc)
            labels[x] = k
    if two_pass:
        for t in range(n):
            x = order[t]
            if labels[x] < 0:
                k, d = _nearest(q, u, x, cq, cu, n_clusters)
                _add(q, u, w, x, k, delta, centre_unc, big, cl, inc, acc)
                labels[x] = k
    return labels, cq[:n_clusters].copy(), cu[:n_clusters].copy()


@nb.njit(cache=True)
def nearest_concept(q, u, centers_q, centers_u):
    """Index of the concept nearest to the point ``(q, u)`` (eq. 14, 15); ties: lowest index.

    Parameters
    ----------
    q, u : ndarray of shape (m,), float64
        The point.
    centers_q, centers_u : ndarray of shape (k, m), float64
        The concepts' ``Q_FC`` and ``U_FC``.

    Returns
    -------
    int
        ``argmin_j fuzzy_distance(centers_q[j], centers_u[j], q, u)``, the first on ties.
    """
    best = 0
    best_d = fuzzy_distance(centers_q[0], centers_u[0], q, u)
    for j in range(1, centers_q.shape[0]):
        d = fuzzy_distance(centers_q[j], centers_u[j], q, u)
        if d < best_d:
            best = j
            best_d = d
    return best
