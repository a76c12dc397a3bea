"""Slow, obviously correct references for the clustering kernels and the hierarchy (SPEC 5, 6).

Plain Python over lists: every representative is recomputed from scratch over its members after
every assignment, exactly as eq. 11 and 12 are written. The sums run over the members in the
order they joined, with the same expressions as the kernels, so small cases agree bit for bit.
"""

from __future__ import annotations

import math

DELTA = 1e-9


def distance(q1, u1, q2, u2):
    """Eq. 9-10 (and 14-15)."""
    acc = 0.0
    for a, b, c, d in zip(q1, u1, q2, u2, strict=True):
        t = abs(a - c) / ((b + 1.0) * (d + 1.0))
        acc += t * t
    return math.sqrt(acc)


def representative(members, q, u, w, centre_unc=False):
    """``(Q_FC, U_FC)`` of the members (eq. 11, 12), from scratch."""
    m = len(q[0])
    if len(members) == 1:
        x = members[0]
        cu = [(1.0 / (w[x] / (u[x][i] + DELTA)) if centre_unc else 0.0) for i in range(m)]
        return list(q[x]), cu
    cq, cu = [], []
    for i in range(m):
        num = 0.0
        den = 0.0
        shift = q[members[0]][i]  # the founder's q, as the kernel keeps its sums
        for x in members:
            num += w[x] * (q[x][i] - shift) / (u[x][i] + DELTA)
            den += w[x] / (u[x][i] + DELTA)
        cq.append(shift + num / den)
    wsum = 0.0
    for x in members:
        wsum += w[x]
    for i in range(m):
        spread = 0.0
        den = 0.0
        for x in members:
            spread += w[x] * (abs(q[x][i] - cq[i]) / (u[x][i] + 1.0))
            den += w[x] / (u[x][i] + DELTA)
        cu.append(spread / wsum + (1.0 / den if centre_unc else 0.0))
    return cq, cu


def nearest(x, q, u, reps):
    """Index of the nearest representative to point ``x``; ties: lowest index."""
    best, best_d = 0, distance(q[x], u[x], *reps[0])
    for k in range(1, len(reps)):
        d = distance(q[x], u[x], *reps[k])
        if d < best_d:
            best, best_d = k, d
    return best, best_d


def bsas(q, u, w, order, eps, max_clusters=None, two_pass=False, centre_unc=False):
    """BSAS / MBSAS as in Theodoridis & Koutroumbas, returning (labels, centers_q, centers_u)."""
    n = len(q)
    cap = n if max_clusters is None else max_clusters
    labels = [-1] * n
    members: list[list[int]] = []
    reps: list[tuple[list[float], list[float]]] = []
    for x in order:
        if reps:
            k, d = nearest(x, q, u, reps)
        if not reps or (d > eps and len(reps) < cap):
            members.append([x])
            reps.append(representative([x], q, u, w, centre_unc))
            labels[x] = len(reps) - 1
        elif not two_pass:
            members[k].append(x)
            reps[k] = representative(members[k], q, u, w, centre_unc)
            labels[x] = k
    if two_pass:
        for x in order:
            if labels[x] < 0:
                k, _ = nearest(x, q, u, reps)
                members[k].append(x)
                reps[k] = representative(members[k], q, u, w, centre_unc)
                labels[x] = k
    return labels, [r[0] for r in reps], [r[1] for r in reps]


def hierarchy(q, u, thresholds, w=None, orders=None, *, two_pass=False, centre_unc=False,
              inherit=True):
    """Levels as lists of dicts (center_q, center_u, action_values, children, states, weight).

    ``orders`` optionally gives the presentation order of each level (default: given order).
    Building stops after a level with a single concept.
    """
    w = [1.0] * len(q) if w is None else list(w)
    pq, pu, pw = [list(r) for r in q], [list(r) for r in u], w
    pav = [list(r) for r in q]
    pstates = [[i] for i in range(len(q))]
    levels = []
    for j, eps in enumerate(thresholds):
        order = list(range(len(pq))) if orders is None else list(orders[j])
        labels, cq, cu = bsas(pq, pu, pw, order, eps, two_pass=two_pass, centre_unc=centre_unc)
        concepts = []
        for c in range(len(cq)):
            children = [i for i in range(len(pq)) if labels[i] == c]
            states = sorted(s for i in children for s in pstates[i])
            weight = 0.0
            for i in children:
                weight += pw[i]
            if not levels or not inherit:
                av = cq[c]
            else:
                means = [sum(pu[i]) / len(pu[i]) for i in children]
                low = min(means)
                av = pav[next(i for i, mu in zip(children, means, strict=True)
                              if mu <= low + 1e-12)]
            concepts.append({"center_q": cq[c], "center_u": cu[c], "action_values": av,
                             "children": children, "states": states, "weight": weight})
        levels.append(concepts)
        pq = [c["center_q"] for c in concepts]
        pu = [c["center_u"] for c in concepts]
        pw = [c["weight"] for c in concepts]
        pav = [c["action_values"] for c in concepts]
        pstates = [c["states"] for c in concepts]
        if len(concepts) == 1:
            break
    return levels
