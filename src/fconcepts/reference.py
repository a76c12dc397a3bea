"""Slow, plainly written pure-Python versions of the kernels: the reference they are tested
against (bit for bit, same random stream) and the baseline of ``fconcepts bench``.

Nothing here is fast; it is meant to be obviously right. Same algorithms as
:func:`fconcepts._kernels.learning.run_episodes` and
:func:`fconcepts._kernels.evaluation.greedy_rollouts`, in the same order of operations, and the
same world interface as :mod:`fconcepts._kernels.world`: :func:`reset` and :func:`step` of a
finite world's outcome tables, an agent's id read from its percept table.
"""

from __future__ import annotations

import math

import numpy as np

_MASK = (1 << 64) - 1


class Xoshiro256:
    """xoshiro256** on Python ints, the same stream as :mod:`fconcepts._kernels.rng`."""

    def __init__(self, state: np.ndarray) -> None:
        self.s = [int(x) for x in state]

    @staticmethod
    def _rotl(x: int, k: int) -> int:
        return ((x << k) | (x >> (64 - k))) & _MASK

    def next_u64(self) -> int:
        s0, s1, s2, s3 = self.s
        result = (self._rotl((s1 * 5) & _MASK, 7) * 9) & _MASK
        t = (s1 << 17) & _MASK
        s2 ^= s0
        s3 ^= s1
        s1 ^= s2
        s0 ^= s3
        s2 ^= t
        s3 = self._rotl(s3, 45)
        self.s = [s0, s1, s2, s3]
        return result

    def uniform(self) -> float:
        return float(self.next_u64() >> 11) * (1.0 / 9007199254740992.0)


def total(xs: list[float]) -> float:
    """``xs`` added up from the left, one by one, as the kernels' loops add (Python's
    ``sum`` of floats is compensated from Python 3.12 on, so it is not used here)."""
    acc = 0.0
    for x in xs:
        acc += x
    return acc


def softmax_sample(vals: list[float], tau: float, rng: Xoshiro256) -> int:
    mx = max(vals)
    weights = [math.exp((v - mx) / tau) for v in vals]
    r = rng.uniform() * total(weights)
    acc = 0.0
    for i, w in enumerate(weights[:-1]):
        acc += w
        if r < acc:
            return i
    return len(vals) - 1


def bonus_values(q: list[float], c: list[int], beta: float) -> list[float]:
    """The values the count-bonus learner's softmax is over: ``Q(s, a) + beta / sqrt(C(s, a)
    + 1)`` for each action (the kernel's order of operations: the count plus 1.0, its square
    root, beta divided by it, added to Q)."""
    return [float(qa) + beta / math.sqrt(float(ca) + 1.0) for qa, ca in zip(q, c, strict=True)]


def nearest(q: list[float], u: list[float], rows: range, cq: np.ndarray, cu: np.ndarray) -> int:
    """Nearest concept row (eq. 14, 15), ties to the lowest row.

    Eq. 15 as the kernel computes it: ``|q_i - Q_i| * (w_i * W_i)`` with ``w = 1 / (u + 1)``
    and ``W = 1 / (U + 1)``.
    """
    w = [1.0 / (x + 1.0) for x in u]
    cw = 1.0 / (np.asarray(cu, dtype=float) + 1.0)
    best, best_d = rows.start, math.inf
    for c in rows:
        d = 0.0
        for i in range(len(q)):
            t = abs(q[i] - float(cq[c, i])) * (w[i] * float(cw[c, i]))
            d += t * t
        if d < best_d:
            best, best_d = c, d
    return best


def reset(start: list[float], rng: Xoshiro256) -> int:
    """A start state drawn from the start distribution ``start`` (the world's, as a list of
    floats): one uniform draw."""
    r0, acc = rng.uniform(), 0.0
    for k, p in enumerate(start):
        acc += p
        if r0 < acc:
            return k
    return len(start) - 1


def step(world, s_w: int, a: int, rng: Xoshiro256) -> tuple[int, float, bool, int]:
    """Take ``a`` in ``s_w``: ``(next state, reward, done, outcome index)``; one uniform draw
    when ``(s_w, a)`` has several outcomes, none otherwise."""
    j = s_w * world.n_actions + a
    lo, hi = int(world.offsets[j]), int(world.offsets[j + 1])
    k = lo
    if hi - lo > 1:
        r, acc, k = rng.uniform(), 0.0, hi - 1
        for kk in range(lo, hi - 1):
            acc += float(world.prob[kk])
            if r < acc:
                k = kk
                break
    return int(world.next_state[k]), float(world.reward[k]), bool(world.terminal[k]), k


def greedy_rollouts(world, percept, Q, n_episodes, max_steps, rng_state):
    """Pure-Python greedy roll-outs of ``Q`` (ties: lowest action): (returns, lengths,
    success) per episode; success is the world's predicate on the ending outcome
    (``world.success_outcomes``: any terminal one when the world gives none)."""
    rng = Xoshiro256(rng_state)
    goal = [bool(v) for v in world.success_outcomes]
    start = [float(p) for p in world.start]
    returns, lengths, success = [], [], []
    for _ in range(n_episodes):
        s_w, ret, steps, done = reset(start, rng), 0.0, 0, False
        while steps < max_steps:
            row = [float(v) for v in Q[int(percept[s_w])]]
            a = row.index(max(row))
            s_w, r, end, k = step(world, s_w, a, rng)
            ret += r
            steps += 1
            if end:
                done = goal[k]
                break
        returns.append(ret)
        lengths.append(steps)
        success.append(done)
    return np.array(returns), np.array(lengths), np.array(success)


def temperature(cfg, counter: int) -> float:
    """The softmax temperature after ``counter`` episodes or steps (SPEC 2)."""
    return cfg.tau_scale * math.exp(-cfg.tau_decay * counter) + cfg.tau_min


def q_update(Q, U, C, mean, m2, s: int, a: int, r: float, done: bool, s2: int, cfg) -> int:
    """Eq. 1 on ``Q[s, a]`` with the target ``y`` of the transition, the visit count, the
    Welford accumulators of the targets and eq. 5's ``U`` (SPEC 2), in place; returns the new
    count ``C[s, a]``."""
    y = r if done else r + cfg.gamma * float(max(Q[s2]))
    Q[s, a] = (1.0 - cfg.alpha) * Q[s, a] + cfg.alpha * y
    n = int(C[s, a]) + 1
    C[s, a] = n
    delta = y - mean[s, a]
    mean[s, a] += delta / n
    m2[s, a] += delta * (y - mean[s, a])
    U[s, a] = m2[s, a] / (n - 1) / (cfg.K * n + 1.0) if n >= 2 else cfg.U0
    return n


def run_episodes(world, percept, Q, U, C, mean, m2, rng_state, cfg, n_episodes,
                 transfer=None, counter0=0, count_bonus=0.0):
    """Pure-Python Q-learning with uncertainty (SPEC 2) and the paper's transfer (SPEC 7).

    ``Q, U, C, mean, m2`` are (n_ids, m) numpy arrays updated in place, ``cfg`` a
    :class:`fconcepts.learning.LearnerConfig`, ``transfer`` None or a ``HierarchyArrays``
    (levels by the paper, own point, learner's tau), ``count_bonus`` the beta of the
    visit-count bonus in the learner's own softmax (:func:`bonus_values`; 0: none). Returns
    (returns, lengths, cut, advised).
    """
    rng = Xoshiro256(rng_state)
    start = [float(p) for p in world.start]
    H = 0 if transfer is None else len(transfer.level_offsets) - 1
    counter = counter0
    returns, lengths, cuts, advised_all = [], [], [], []
    for _ in range(n_episodes):
        s_w = reset(start, rng)
        s = int(percept[s_w])
        ret, steps, advised, cut = 0.0, 0, 0, True
        while steps < cfg.max_steps:
            tau = temperature(cfg, counter)
            M = int(max(C[s]))
            if M < H:
                lo, hi = transfer.level_offsets[H - M - 1], transfer.level_offsets[H - M]
                norm = math.sqrt(total([float(x) * float(x) for x in Q[s]]))
                if norm == 0.0:
                    fh = int(transfer.top)
                else:
                    fh = nearest([float(x) / norm for x in Q[s]], [float(x) / norm for x in U[s]],
                                 range(int(lo), int(hi)), transfer.center_q, transfer.center_u)
                a = softmax_sample([float(x) for x in transfer.action_values[fh]], tau, rng)
                advised += 1
            elif count_bonus > 0.0:
                a = softmax_sample(bonus_values(Q[s], C[s], count_bonus), tau, rng)
            else:
                a = softmax_sample([float(x) for x in Q[s]], tau, rng)
            s2_w, r, done, _ = step(world, s_w, a, rng)
            s2 = int(percept[s2_w])
            q_update(Q, U, C, mean, m2, s, a, r, done, s2, cfg)
            ret += r
            steps += 1
            if cfg.tau_unit == "step":
                counter += 1
            if done:
                cut = False
                break
            s_w, s = s2_w, s2
        if cfg.tau_unit != "step":
            counter += 1
        returns.append(ret)
        lengths.append(steps)
        cuts.append(cut)
        advised_all.append(advised)
    return (np.array(returns), np.array(lengths), np.array(cuts), np.array(advised_all))
