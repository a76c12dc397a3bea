"""The identification's parts of the learning loop's plain-Python reference
(:mod:`fconcepts.reference_identification`): one run's identification state, the dense
localisation filter (its start, prediction, emission update and fall-back to the prior), the
posterior's mean, draw and confidence (the gate), and the reward signature. Like the rest of
the reference it is meant to be obviously right, not fast; the sparse filter is
:mod:`fconcepts.reference_sparse`.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import NamedTuple

import numpy as np

from fconcepts._kernels.identification import IDENT_LOCALISE, IDENT_NONE, IDENT_SIGNATURE
from fconcepts.reference import total

REWARD_TOL = 1e-9  # a reward matches the source model's when within this (rewards are discrete)


class IdentState(NamedTuple):
    """One run's identification state, the kernel's arrays (updated in place)."""

    rsum: np.ndarray  # (n_ids, m) reward-signature: sum of rewards per (s, a)
    rsq: np.ndarray  # (n_ids, m) and of their squares
    belief: np.ndarray  # (n_ids, X) localisation: soft counts of each id's source states
    belief_tot: np.ndarray  # (n_ids,) filtered visits per id
    belief_floor: np.ndarray = np.zeros(0)  # (n_ids,) the sparse filter: floor mass per id
    smax: np.ndarray = np.zeros(0)  # (n_ids,) and the largest tracked soft count per id


def start_state(identification, n_ids: int, m: int) -> IdentState:
    """A fresh identification state: zero reward sums (reward-signature) or zero soft counts
    over the source's states (localisation), the other arrays empty."""
    e2 = np.zeros((0, 0))
    mode = IDENT_NONE if identification is None else identification.mode
    if mode == IDENT_LOCALISE:
        X = len(identification.prior)
        extra = (np.zeros(n_ids), np.zeros(n_ids)) if identification.sparse else ()
        return IdentState(e2, e2, np.zeros((n_ids, X)), np.zeros(n_ids), *extra)
    if mode == IDENT_SIGNATURE:
        return IdentState(np.zeros((n_ids, m)), np.zeros((n_ids, m)), e2, np.zeros(0))
    return IdentState(e2, e2, e2, np.zeros(0))


# -- the localisation filter (docs/identification.md, "localisation") ------------------------

class FilterModel(NamedTuple):
    """An :class:`fconcepts.identification.Identification`'s filter, as plain lists: the
    source's model (outcomes of ``(x, a)`` are ``off[x * m + a]:off[x * m + a + 1]`` of
    ``p``, ``next``, ``r``), its prior, and the options ``eps``, ``c0``, ``kappa``."""

    m: int
    off: list[int]
    p: list[float]
    next: list[int]
    r: list[float]
    prior: list[float]
    eps: float
    c0: float
    kappa: float

    @classmethod
    def of(cls, ident) -> FilterModel:
        mod = ident.model
        return cls(int(mod.n_actions), [int(v) for v in mod.off], [float(v) for v in mod.p],
                   [int(v) for v in mod.next], [float(v) for v in mod.r],
                   [float(v) for v in ident.prior], float(ident.eps), float(ident.c0),
                   float(ident.kappa))


def evidence(count: float, c0: float, prior_x: float, kappa: float) -> float:
    """``E(x, s)^kappa`` of an id whose soft count of source state x is ``count``:
    ``E = 1 + count / (c0 prior(x))``; a fresh pair (count 0) gives no evidence, 1, and so
    does a source state outside the prior's support (prior 0, where E is undefined)."""
    if count <= 0.0 or prior_x <= 0.0:
        return 1.0
    try:
        return (1.0 + count / (c0 * prior_x)) ** kappa
    except OverflowError:  # Python raises where the kernel's pow, IEEE's, gives infinity
        return math.inf


def emit(s: int, pred: list[float], fm: FilterModel, state: IdentState,
         events: Counter) -> list[float]:
    """The filter of id ``s`` from the prediction ``pred``: ``pred(x) * E(x, s)^kappa``
    normalised (the prior, normalised, if that has no finite positive mass); then the soft
    counts of ``s`` take the filter and its visit count one."""
    counts = state.belief[s]
    w = [pred[x] * evidence(float(counts[x]), fm.c0, fm.prior[x], fm.kappa) if pred[x] > 0.0
         else pred[x] for x in range(len(pred))]
    z = total(w)
    if not (z > 0.0 and math.isfinite(z)):
        events["emission-fallback"] += 1
        w, z = fm.prior, total(fm.prior)
    filt = [v / z for v in w]
    for x in range(len(filt)):
        counts[x] += filt[x]
    state.belief_tot[s] += 1.0
    return filt


def filter_start(s: int, fm: FilterModel, state: IdentState, events: Counter) -> list[float]:
    """The filter at an episode's first id ``s``: the prior times the emission of ``s``."""
    return emit(s, fm.prior, fm, state, events)


def predict(filt: list[float], a: int, r: float, fm: FilterModel) -> tuple[list[float], float]:
    """``pred(x') = sum_x filt(x) sum_o p_o [r_o = r] [x'_o = x']`` over every outcome ``o``
    of the source's model for ``(x, a)`` that did not end the episode, unnormalised, and the
    mass it adds up to (summed in the order the terms are made)."""
    pred, z = [0.0] * len(filt), 0.0
    for x in range(len(filt)):
        j = x * fm.m + a
        for o in range(fm.off[j], fm.off[j + 1]):
            if fm.next[o] >= 0 and abs(fm.r[o] - r) <= REWARD_TOL:
                pred[fm.next[o]] += filt[x] * fm.p[o]
                z += filt[x] * fm.p[o]
    return pred, z


def filter_step(filt: list[float], a: int, r: float, s2: int, fm: FilterModel,
                state: IdentState, events: Counter) -> list[float]:
    """The filter of the next id ``s2`` after action ``a`` and reward ``r``: the prediction,
    normalised and mixed with the prior, ``(1 - eps) pred + eps prior`` (the prior alone if
    no source state predicts ``r``), then the emission of ``s2``."""
    pred, z = predict(filt, a, r, fm)
    if z > 0.0:
        pred = [(1.0 - fm.eps) * pred[x] / z + fm.eps * fm.prior[x] for x in range(len(pred))]
    else:
        events["prior-fallback"] += 1
        pred = fm.prior
    return emit(s2, pred, fm, state, events)


def posterior_mean(filt: list[float], src_q: np.ndarray) -> list[float]:
    """``v(a) = sum_x filt(x) Q_src(x, a)``."""
    m = src_q.shape[1]
    return [total([filt[x] * float(src_q[x, i]) for x in range(len(filt)) if filt[x] > 0.0])
            for i in range(m)]


def posterior_draw(filt: list[float], u: float) -> int:
    """The source state drawn by the uniform ``u``: the first whose cumulative mass exceeds
    ``u``; if rounding leaves ``u`` beyond the total, the last state with mass."""
    acc = 0.0
    for x, b in enumerate(filt):
        acc += b
        if u < acc:
            return x
    return max(x for x, b in enumerate(filt) if b > 0.0)


def greedy_actions(src_q: np.ndarray) -> list[int]:
    """The source's greedy action in each of its states (ties: the lowest action)."""
    rows = [[float(v) for v in row] for row in src_q]
    return [row.index(max(row)) for row in rows]


def confidence(filt: list[float], greedy: list[int], m: int) -> float:
    """The gate's measure: the largest posterior mass on one action being the source's greedy
    action ``greedy[x]``."""
    mass = [0.0] * m
    for x, b in enumerate(filt):
        if b > 0.0:
            mass[greedy[x]] += b
    return max(mass)


# -- the reward signature (docs/identification.md, "reward-signature") -----------------------

def signature_concept(s: int, C: np.ndarray, state: IdentState, rows: range, sig) -> int:
    """The concept among ``rows`` with the greatest log prior plus Gaussian log-likelihood of
    the rewards the target saw in ``s`` (ties: the lowest row)."""
    best, best_ll = rows.start, -math.inf
    for c in rows:
        ll = float(sig.sig_logprior[c])
        for i in range(C.shape[1]):
            n = int(C[s, i])
            if n == 0:
                continue
            rbar = float(state.rsum[s, i]) / n
            s2 = max(float(state.rsq[s, i]) / n - rbar * rbar, 0.0)
            v = float(sig.sig_var[c, i]) + sig.noise_var
            d = rbar - float(sig.sig_mean[c, i])
            ll -= 0.5 * n * (math.log(v) + (d * d + s2) / v)
        if ll > best_ll:
            best, best_ll = c, ll
    return best


# -- the advice of a state, and the hand-over ------------------------------------------------
