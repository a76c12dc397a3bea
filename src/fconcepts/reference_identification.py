"""Slow, plainly written pure-Python reference of the learner running a transfer policy: every
option of the paper's schedule (levels, query points, advice length, fading, hand-over) and the
mapping-free identification inside the learning loop (issue 7): the localisation filter (its
start, prediction, emission update and fall-back to the prior), posterior sampling, the gate,
the reward signature, and model matching (the same filter over an abstract model), the filters
themselves in :mod:`fconcepts.reference_filter` and :mod:`fconcepts.reference_sparse`. The kernel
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
from fconcepts.reference_filter import (
    FilterModel,
    IdentState,
    confidence,
    filter_start,
    filter_step,
    greedy_actions,
    posterior_draw,
    posterior_mean,
    signature_concept,
    start_state,
)
from fconcepts.reference_sparse import SparseFilter

__all__ = ["IdentState", "Result", "run_episodes", "start_state"]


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
                adv.h = adv.sf.hypothesis(rng.uniform(), adv.ident.commit_mode)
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
                    adv.h = adv.sf.hypothesis(rng.uniform(), adv.ident.commit_mode)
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
