"""Slow, plainly written pure-Python reference of the learner running a transfer policy: every
option of the paper's schedule (levels, query points, advice length, fading, hand-over) and the
mapping-free identification inside the learning loop (issue 7): the localisation filter (its
start, prediction, emission update and fall-back to the prior), posterior sampling, the gate,
the reward signature, and model matching (the same filter over an abstract model). The kernel
:func:`fconcepts._kernels.learning.run_episodes` is tested against it bit for bit
(``tests/test_reference_identification.py``).

It is built on :mod:`fconcepts.reference` (the random stream, softmax, nearest-concept lookup,
world steps and Q-learning update) and, like it, is meant to be obviously right, not fast. It
reads what the user gave: the :class:`fconcepts.transfer.TransferPolicy`'s fields (hierarchy
arrays and options) and the :class:`fconcepts.identification.Identification`'s arrays (the
source's model, values, prior, signatures), never the kernel bundles built from them. The
filter's prediction runs the plain loop over every outcome of the source's model (the kernel
reads the model split by reward when it can, which must give the same sums). Random numbers
are drawn in the kernel's order; per step:

1. with pi-reuse, one uniform (the past policy acts if it is below psi);
2. else, while the state is advised (``M`` below the advice length): with ``fade`` one uniform
   (the advice is taken if ``u * n >= M``); if the advice is taken, with posterior sampling one
   uniform (the source state), then one for the softmax over the advised values; otherwise one
   for the softmax over the target's own Q (with a count bonus, over Q plus the bonus:
   still one draw);
3. the world's step (one uniform when the pair has several outcomes).

Each episode starts with one uniform (the start state).
"""

from __future__ import annotations

import math
from collections import Counter
from typing import NamedTuple

import numpy as np

from fconcepts._kernels.identification import IDENT_LOCALISE, IDENT_NONE, IDENT_SIGNATURE
from fconcepts.reference import (
    Xoshiro256,
    bonus_values,
    nearest,
    q_update,
    reset,
    softmax_sample,
    step,
    temperature,
    total,
)
from fconcepts.reference_sparse import SparseFilter

REWARD_TOL = 1e-9  # a reward matches the source model's when within this (rewards are discrete)


class IdentState(NamedTuple):
    """One run's identification state, the kernel's arrays (updated in place)."""

    rsum: np.ndarray  # (n_ids, m) reward-signature: sum of rewards per (s, a)
    rsq: np.ndarray  # (n_ids, m) and of their squares
    belief: np.ndarray  # (n_ids, X) localisation: soft counts of each id's source states
    belief_tot: np.ndarray  # (n_ids,) filtered visits per id
    belief_floor: np.ndarray = np.zeros(0)  # (n_ids,) the sparse filter: floor mass per id
    smax: np.ndarray = np.zeros(0)  # (n_ids,) and the largest tracked soft count per id


class Result(NamedTuple):
    """Per episode what the kernel records, per level the advised counts, and ``events``:
    how often each branch ran (``advised``, ``fade-declined``, ``gate-declined``,
    ``handover``, ``prior-fallback``, ``signature``, ``sampled``, ``reused``, ``bonus``, ...),
    so that a test can tell that the branch it compares did run."""

    returns: np.ndarray
    lengths: np.ndarray
    cut: np.ndarray
    advised: np.ndarray
    advised_optimal: np.ndarray
    level_advised: np.ndarray
    level_optimal: np.ndarray
    rng_state: list[int]
    events: Counter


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

class Advisor:
    """What a :class:`fconcepts.transfer.TransferPolicy` does in one run, step by step."""

    def __init__(self, policy, state: IdentState, events: Counter) -> None:
        self.state, self.events = state, events
        self.localise = self.signature = self.sample = self.flat = False
        self.handover, self.H, self.n = "off", 0, 0  # no policy: nothing is advised
        self.sf: SparseFilter | None = None
        self.commit, self.h = False, -1  # committed hypotheses: the source state acted on
        self.lazy = self.resting = False  # the resting filter
        if policy is not None:
            self._read(policy)

    def _read(self, policy) -> None:
        arr = policy.arrays
        self.off = [int(o) for o in arr.level_offsets]
        self.H = len(self.off) - 1
        self.n = int(policy.advise_visits or self.H)  # advise while M < n
        self.cq, self.cu = np.asarray(arr.center_q, float), np.asarray(arr.center_u, float)
        self.av = np.asarray(arr.action_values, float)
        self.top, self.tau = int(arr.top), float(policy.tau or 0.0)
        self.flat, self.query = policy.levels == "flat", policy.query_points
        self.handover, self.fade = policy.handover, bool(policy.fade)
        self.ident = policy.identification
        mode = IDENT_NONE if self.ident is None else self.ident.mode
        self.localise, self.signature = mode == IDENT_LOCALISE, mode == IDENT_SIGNATURE
        self.sample = self.localise and self.ident.sample
        self.gate = float(self.ident.gate) if self.localise else 0.0
        self.greedy = greedy_actions(self.ident.src_q) if self.gate > 0.0 else []
        self.fm = FilterModel.of(self.ident) if self.localise else None
        self.filt: list[float] = []
        # the sparse filter (issue 14), where localisation asks for it (never for oracle-state)
        self.sf = SparseFilter(self.ident, self.state, self.events) if (
            self.localise and self.ident.sparse and self.ident.truth is None) else None
        self.commit = self.sf is not None and self.ident.commit
        self.lazy, self.resting = self.commit and self.ident.lazy, False  # the resting filter
        # oracle-state (known mapping): the belief is the point mass on the true source state
        truth = None if self.ident is None else self.ident.truth
        self.truth = None if truth is None else [int(x) for x in truth]

    def believe(self, s_w: int) -> list[float]:
        """oracle-state's belief in world state ``s_w``: all mass on its source state."""
        self.events["oracle_state"] += 1
        filt = [0.0] * len(self.fm.prior)
        filt[self.truth[s_w]] = 1.0
        return filt

    def level(self, M: int) -> int:
        """The level the paper's lookup reads for a state visited M times."""
        return 1 if self.flat else self.H - M

    def lookup(self, s: int, s_w: int, M: int, Q: np.ndarray, U: np.ndarray) -> int:
        """The paper's lookup (SPEC 7 step 3): the nearest concept of the level to the target's
        own point of ``s`` (the top concept while L = 0), or to the query point of ``s_w``."""
        lev = self.level(M)
        rows = range(self.off[lev - 1], self.off[lev])
        if self.query is not None:
            return nearest([float(x) for x in self.query[0][s_w]],
                           [float(x) for x in self.query[1][s_w]], rows, self.cq, self.cu)
        norm = math.sqrt(total([float(x) * float(x) for x in Q[s]]))
        if norm == 0.0:
            return self.top
        return nearest([float(x) / norm for x in Q[s]], [float(x) / norm for x in U[s]], rows,
                       self.cq, self.cu)

    def values(self, s: int, s_w: int, M: int, Q, U, C, u: float | None = None,
               handover: bool = False) -> list[float]:
        """The values the advice of ``s`` acts on: the committed hypothesis's source values
        (but for a hand-over), the posterior mean of the source's values (or, given the
        uniform ``u`` of posterior sampling, one drawn source state's), the concept of the
        signature (once an action was tried), else the paper's lookup's."""
        if self.commit and not handover:
            self.events["committed"] += 1
            return [float(v) for v in self.ident.src_q[self.h]]
        if self.localise:
            if u is not None:
                self.events["sampled"] += 1
                x = self.sf.draw(u) if self.sf is not None else posterior_draw(self.filt, u)
                return [float(v) for v in self.ident.src_q[x]]
            if self.sf is not None:
                return self.sf.values()
            return posterior_mean(self.filt, self.ident.src_q)
        if self.signature and M > 0:
            self.events["signature"] += 1
            lev = self.ident.sig_level
            c = signature_concept(s, C, self.state, range(self.off[lev - 1], self.off[lev]),
                                  self.ident)
        else:
            c = self.lookup(s, s_w, M, Q, U)
        return [float(v) for v in self.av[c]]

    def advises(self, M: int, rng: Xoshiro256) -> bool:
        """Whether a state visited M times is advised: M below the advice length, the fading
        draw (probability ``1 - M / n``) and the gate passed."""
        if M >= self.n:
            return False
        if self.fade and not rng.uniform() * self.n >= M:
            self.events["fade-declined"] += 1
            return False
        m = self.av.shape[1]
        conf = (lambda: self.sf.confidence(self.greedy)) if self.sf is not None else (
            lambda: confidence(self.filt, self.greedy, m))
        if self.gate > 0.0 and not conf() >= self.gate:
            self.events["gate-declined"] += 1
            return False
        return True

    def hand_over(self, s: int, s_w: int, Q, U, C) -> None:
        """When the advice of ``s`` ends: ``seed`` writes the advised values (the posterior
        mean, never a sample; the lookup's level 1) into Q(s), ``untried`` into its untried
        actions only, ``explore`` raises the untried actions to the best tried value."""
        self.events["handover"] += 1
        m = Q.shape[1]
        untried = [i for i in range(m) if C[s, i] == 0]
        if self.handover == "explore":
            best = max(float(Q[s, i]) for i in range(m) if C[s, i] > 0)
            for i in untried:
                Q[s, i] = best
            return
        vals = self.values(s, s_w, self.H - 1, Q, U, C, handover=True)
        for i in (range(m) if self.handover == "seed" else untried):
            Q[s, i] = vals[i]


# -- the learning loop ------------------------------------------------------------------------

def run_episodes(world, percept, Q, U, C, mean, m2, rng_state, cfg, n_episodes, policy=None,
                 state: IdentState | None = None, optimal=None, reuse=None,
                 counter0: int = 0, count_bonus: float = 0.0) -> Result:
    """Pure-Python Q-learning with uncertainty (SPEC 2) whose actions ``policy`` (a
    :class:`fconcepts.transfer.TransferPolicy`, or None) advises, with its identification
    state ``state`` (:func:`start_state`; updated in place, so that a run can go on).

    ``Q, U, C, mean, m2`` are (n_ids, m) numpy arrays updated in place, ``cfg`` a
    :class:`fconcepts.learning.LearnerConfig`, ``optimal`` (world states, m) bool scores the
    advised best action, ``reuse`` a :class:`fconcepts.transfer.PolicyReuse`,
    ``count_bonus`` the beta of the visit-count bonus in the target's own softmax
    (:func:`fconcepts.reference.bonus_values`; 0: none).
    """
    rng, events = Xoshiro256(rng_state), Counter()
    if state is None:
        state = start_state(None if policy is None else policy.identification, len(Q),
                            world.n_actions)
    start = [float(p) for p in world.start]
    adv = Advisor(policy, state, events)
    counter = counter0
    level_advised, level_optimal = np.zeros(adv.H + 1, np.int64), np.zeros(adv.H + 1, np.int64)
    per_episode: list[tuple] = []
    for _ in range(n_episodes):
        s_w = reset(start, rng)
        s = int(percept[s_w])
        if adv.sf is not None:
            adv.sf.start(s)
            adv.resting = False
            if adv.commit:
                adv.h = adv.sf.draw(rng.uniform())
        elif adv.localise:
            adv.filt = adv.believe(s_w) if adv.truth is not None else \
                filter_start(s, adv.fm, state, events)
        ret, steps, advised, good, cut = 0.0, 0, 0, 0, True
        psi = 0.0 if reuse is None else float(reuse.psi)
        while steps < cfg.max_steps:
            tau = temperature(cfg, counter)
            M = int(max(C[s]))
            if reuse is not None and rng.uniform() < psi:
                events["reused"] += 1
                a = int(reuse.policy[s_w])
            elif adv.advises(M, rng):
                u = rng.uniform() if adv.sample else None
                vals = adv.values(s, s_w, M, Q, U, C, u)
                a = softmax_sample(vals, adv.tau if adv.tau > 0.0 else tau, rng)
                events["advised"] += 1
                advised += 1
                level = 1 if adv.flat else max(1, adv.H - M)
                level_advised[level] += 1
                if optimal is not None and optimal[s_w, vals.index(max(vals))]:
                    good += 1
                    level_optimal[level] += 1
            elif count_bonus > 0.0:
                events["bonus"] += 1
                a = softmax_sample(bonus_values(Q[s], C[s], count_bonus), tau, rng)
            else:
                a = softmax_sample([float(x) for x in Q[s]], tau, rng)
            s2_w, r, done, _ = step(world, s_w, a, rng)
            s2 = int(percept[s2_w])
            n = q_update(Q, U, C, mean, m2, s, a, r, done, s2, cfg)
            if adv.signature:
                state.rsum[s, a] += r
                state.rsq[s, a] += r * r
            if adv.handover != "off" and M < adv.n and n == adv.n:  # the advice of s ends
                adv.hand_over(s, s_w, Q, U, C)
            if adv.lazy and not done and int(max(C[s2])) >= adv.n:
                events["rested"] += 1  # s2 is advised no more: the filter rests
                adv.resting = True
                adv.h = adv.sf.carry(adv.h, a, r)
            elif adv.sf is not None and not done:
                if adv.resting:  # the filter resumes from the carried hypothesis
                    adv.h = adv.sf.carry(adv.h, a, r)
                    adv.sf.resume(adv.h, s2)
                    adv.resting = False
                else:
                    adv.sf.step(a, r, s2)
                    if adv.commit:
                        adv.h = adv.sf.follow(adv.h, a, r)
                if adv.commit and (adv.h < 0 or adv.h not in adv.sf.w):
                    events["redrawn"] += 1
                    adv.h = adv.sf.draw(rng.uniform())
            elif adv.localise and not done:
                adv.filt = adv.believe(s2_w) if adv.truth is not None else \
                    filter_step(adv.filt, a, r, s2, adv.fm, state, events)
            ret += r
            steps += 1
            if reuse is not None:
                psi *= float(reuse.upsilon)
            if cfg.tau_unit == "step":
                counter += 1
            if done:
                cut = False
                break
            s_w, s = s2_w, s2
        if adv.sf is not None and adv.sf.smooth:
            adv.sf.finish(not cut and not adv.resting, a, r)
        if cfg.tau_unit != "step":
            counter += 1
        per_episode.append((ret, steps, cut, advised, good))
    cols = list(zip(*per_episode, strict=True))
    return Result(np.array(cols[0], float), np.array(cols[1], np.int64),
                  np.array(cols[2], bool), np.array(cols[3], np.int64),
                  np.array(cols[4], np.int64), level_advised, level_optimal, rng.s, events)
