"""The sparse localisation filter in plain Python (issue 14): what
:mod:`fconcepts._kernels.sparse_filter` computes, written to be read, with the tracked part as
a dict (its insertion order is the kernel's list order) and every sum in the kernel's order,
so that the two agree bit for bit (``tests/test_sparse_filter.py``,
``tests/test_reference_identification.py``).

    b(x) = w(x) + lam * prior(x)

The tracked part ``w`` goes through the source's model (outcomes of the reward's class), the
floor ``lam`` stays prior-shaped (times the likelihood of the reward under the prior); the
emission of id ``s`` uses the soft counts ``belief(s, x) + floor(s) prior(x)``; tracked states
below the pruning share go to the floor, a floor above the expansion share is spread back
onto the prior's support. See the kernel module's docstring for the derivation.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from fconcepts._kernels.identification import REWARD_TOL


class SparseFilter:
    """One run's sparse filter over the source's states: ``start(s)`` at an episode's first
    id, ``step(a, r, s2)`` after each non-final transition (``resume(h, s2)`` instead after the
    resting filter's rest); ``values()``, ``draw(u)`` and
    ``confidence(greedy)`` read the belief. ``state`` (an ``IdentState`` with the sparse
    fields) holds the run's soft counts and is updated in place."""

    def __init__(self, ident, state, events: Counter) -> None:
        bundle = ident.kernel_bundle(ident.model.n_actions)
        self.m = ident.model.n_actions
        self.prior = [float(v) for v in bundle.prior]
        self.sup = [int(x) for x in bundle.prior_sup]
        self.rew = [float(v) for v in bundle.rew]
        self.cls_off = [int(v) for v in bundle.cls_off]
        self.cls_next = [int(v) for v in bundle.cls_next]
        self.cls_p = [float(v) for v in bundle.cls_p]
        self.floor_like = [float(v) for v in bundle.floor_like]
        self.prior_q = [float(v) for v in bundle.prior_q]
        self.prior_best = [float(v) for v in bundle.prior_best]
        self.cdf = [float(v) for v in bundle.prior_cdf]
        self.src_q = np.asarray(bundle.src_q, float)
        self.eps, self.c0 = float(bundle.eps), float(bundle.c0)
        self.prune, self.expand = float(bundle.sp_prune), float(bundle.sp_expand)
        self.start_prior = [(int(x), float(p)) for x, p in zip(bundle.start_sup, bundle.start_p,
                                                                 strict=True)]
        self.state, self.events = state, events
        self.w: dict[int, float] = {}
        self.lam = 0.0
        # smoothing: the source's whole model (for an episode's end) and the episode's trail,
        # one (id, action, reward class or -1, [(x, w, e), ...]) per filtered step
        self.smooth = bool(bundle.smooth)
        self.mod = (bundle.mod_off, bundle.mod_p, bundle.mod_next, bundle.mod_r)
        self.e: dict[int, float] = {}
        self.trail: list[tuple[int, int, int, list[tuple[int, float, float]]]] = []

    # -- the filter -------------------------------------------------------------------------

    def _reward_class(self, r: float) -> int:
        """The class of reward ``r`` among the model's distinct rewards, -1 if none."""
        return next((k for k in reversed(range(len(self.rew)))
                     if abs(self.rew[k] - r) <= REWARD_TOL), -1)

    def start(self, s: int) -> None:
        """The belief at an episode's first id ``s``: all floor (or ``1 - eps`` of the
        start-state prior on its states and ``eps`` in the floor), times the emission of
        ``s``."""
        if self.start_prior:
            self.events["start-prior"] += 1
            self.w = {x: (1.0 - self.eps) * p for x, p in self.start_prior}
            self.lam = self.eps
        else:
            self.w, self.lam = {}, 1.0
        self._emit(s)
        self._push(s, -1, -1)

    def step(self, a: int, r: float, s2: int) -> None:
        """After action ``a``, reward ``r`` and the non-final next id ``s2``."""
        c = self._reward_class(r)
        pred: dict[int, float] = {}
        total, lam = 0.0, 0.0
        if c >= 0:
            X = len(self.prior)
            for x, bx in self.w.items():
                row = (c * self.m + a) * X + x
                for o in range(self.cls_off[row], self.cls_off[row + 1]):
                    x2 = self.cls_next[o]
                    v = bx * self.cls_p[o]
                    pred[x2] = pred.get(x2, 0.0) + v
                    total += v
            lam = self.lam * self.floor_like[c * self.m + a]
        z = total + lam
        if z > 0.0:
            self.w = {x: (1.0 - self.eps) * v / z for x, v in pred.items()}
            self.lam = (1.0 - self.eps) * lam / z + self.eps
        else:
            self.events["prior-fallback"] += 1
            self.w, self.lam = {}, 1.0
            c = -1
        self._emit(s2)
        self._push(s2, a, c)

    def resume(self, h: int, s: int) -> None:
        """The resting filter's resumption at id ``s``: ``1 - eps`` on the carried hypothesis
        ``h`` and ``eps`` in the floor (all floor when ``h`` is -1), times the emission."""
        self.events["resumed"] += 1
        self.w, self.lam = ({h: 1.0 - self.eps}, self.eps) if h >= 0 else ({}, 1.0)
        self._emit(s)
        self._push(s, -1, -1)

    def _emission(self, s: int, x: int) -> float:
        """``E(x, s) = 1 + floor(s) / c0 + belief(s, x) / (c0 prior(x))`` from the counts as
        they are; 1 where id ``s`` has no evidence on ``x`` or ``x`` no prior."""
        st, c0 = self.state, self.c0
        f, cnt = float(st.belief_floor[s]), float(st.belief[s, x])
        if self.prior[x] > 0.0 and (cnt > 0.0 or f > 0.0):
            return (1.0 + f / c0) + cnt / (c0 * self.prior[x])
        return 1.0

    def _emit(self, s: int) -> None:
        """Emission of ``s``, normalisation, expansion, pruning, and the counts of ``s``."""
        st, prior, c0 = self.state, self.prior, self.c0
        f = float(st.belief_floor[s])
        total = 0.0
        for x in self.w:
            self.w[x] *= self._emission(s, x)
            total += self.w[x]
        lam = self.lam
        lost = lam * (1.0 + float(st.belief_tot[s]) / c0)
        total += lost
        if lam > 0.0 and lam * float(st.smax[s]) / c0 >= self.prune * total:
            self.events["promoted"] += 1
            cut = self.prune * total * c0 / lam
            for x in range(len(prior)):
                cnt = float(st.belief[s, x])
                if cnt >= cut and prior[x] > 0.0:
                    v = lam * cnt / c0
                    self.w[x] = self.w.get(x, 0.0) + v
                    lost -= v
            lost = max(lost, 0.0)
        if not (total > 0.0 and math.isfinite(total)):
            self.events["emission-fallback"] += 1
            self.w = {}
            lost, total = 1.0, 1.0
        self.w = {x: v / total for x, v in self.w.items()}
        lam = lost / total
        if lam > self.expand:
            self.events["expanded"] += 1
            for x in self.sup:
                self.w[x] = self.w.get(x, 0.0) + lam * prior[x]
            lam = 0.0
        kept = {}
        for x, v in self.w.items():
            if v < self.prune:
                lam += v
            else:
                kept[x] = v
        self.w, self.lam = kept, lam
        self.e = {}
        for x, v in self.w.items():
            if self.smooth:  # the emission factor of s on x, for the backward pass
                self.e[x] = self._emission(s, x)
            c = float(st.belief[s, x]) + v
            st.belief[s, x] = c
            if c > st.smax[s]:
                st.smax[s] = c
        st.belief_floor[s] = f + lam
        st.belief_tot[s] += 1.0

    # -- smoothing (fconcepts._kernels.smoothing) -------------------------------------------

    def _push(self, s: int, a: int, c: int) -> None:
        """With smoothing, the step just filtered joins the episode's trail."""
        if self.smooth:
            self.trail.append((s, a, c, [(x, v, self.e[x]) for x, v in self.w.items()]))

    def finish(self, done: bool, a: int, r: float) -> None:
        """At an episode's end (``done``: ended by action ``a`` with reward ``r`` from the
        trail's last step): the backward pass and the corrections of the soft counts."""
        st, X, m = self.state, len(self.prior), self.m
        beta_next: list[float] = []
        for t in reversed(range(len(self.trail))):
            s, _, _, ent = self.trail[t]
            beta: list[float] = []
            chained = False
            if len(ent) == 1:  # one tracked state: its smoothed mass is its filtered one
                beta_next = [1.0]
                continue
            if t == len(self.trail) - 1 and done:
                off, p, nxt, rew = self.mod
                for x, _, _ in ent:
                    row = x * m + a
                    beta.append(sum((float(p[o]) for o in range(int(off[row]), int(off[row + 1]))
                                     if nxt[o] < 0 and abs(float(rew[o]) - r) <= REWARD_TOL),
                                    0.0))
                if any(b > 0.0 for b in beta):
                    num = den = 0.0
                    for (_, w, _), b in zip(ent, beta, strict=True):
                        num += w
                        den += w * b
                    chained = den > 0.0
                    if chained:
                        beta = [b * (num / den) for b in beta]
            elif t < len(self.trail) - 1 and self.trail[t + 1][2] >= 0:
                _, a1, c1, ent1 = self.trail[t + 1]
                g = {x: e * b for (x, _, e), b in zip(ent1, beta_next, strict=True)}
                num = den = 0.0
                for x, w, _ in ent:
                    row = (c1 * m + a1) * X + x
                    v = 0.0
                    for o in range(self.cls_off[row], self.cls_off[row + 1]):
                        v += self.cls_p[o] * g.get(self.cls_next[o], 0.0)
                    beta.append(v)
                    num += w
                    den += w * v
                if den > 0.0 and math.isfinite(den):
                    chained = True
                    beta = [b * (num / den) for b in beta]
            if not chained:  # the chain starts again here: no correction at t
                beta_next = [1.0] * len(ent)
                continue
            self.events["smoothed"] += 1
            for (x, w, _), b in zip(ent, beta, strict=True):
                c = max(float(st.belief[s, x]) + (w * b - w), 0.0)
                st.belief[s, x] = c
                if c > st.smax[s]:
                    st.smax[s] = c
            beta_next = beta
        self.trail = []

    # -- what the advice reads --------------------------------------------------------------

    def values(self) -> list[float]:
        """``v(a) = sum_x b(x) Q_src(x, a)``: the tracked terms, then the floor's."""
        out = [0.0] * self.m
        for x, bx in self.w.items():
            for i in range(self.m):
                out[i] += bx * float(self.src_q[x, i])
        if self.lam > 0.0:
            for i in range(self.m):
                out[i] += self.lam * self.prior_q[i]
        return out

    def draw(self, u: float) -> int:
        """The source state drawn by the uniform ``u``: the tracked states in order, then the
        floor by the prior's cumulative weights."""
        acc = 0.0
        for x, bx in self.w.items():
            acc += bx
            if u < acc:
                return x
        if self.lam > 0.0 or not self.w:
            t = (u - acc) / self.lam if self.lam > 0.0 else u
            x = next((i for i, c in enumerate(self.cdf) if c > t), len(self.cdf) - 1)
            while self.prior[x] <= 0.0 and x > 0:
                x -= 1
            return x
        return list(self.w)[-1]

    def hypothesis(self, u: float, mode: bool) -> int:
        """A committed hypothesis: drawn by the uniform ``u`` (:meth:`draw`), or with ``mode``
        the most believed tracked state (the first of equal ones; the draw when none is
        tracked)."""
        if not mode or not self.w:
            return self.draw(u)
        best, best_w = -1, -1.0
        for x, bx in self.w.items():
            if bx > best_w:
                best, best_w = x, bx
        return best

    def follow(self, h: int, a: int, r: float) -> int:
        """The committed hypothesis ``h`` after action ``a`` and reward ``r``: its successor
        in the model (outcomes of the reward's class) that the filter believes most, the
        first of equal ones; -1 if none is tracked."""
        c = self._reward_class(r)
        if c < 0 or h < 0:
            return -1
        row = (c * self.m + a) * len(self.prior) + h
        best, best_w = -1, 0.0
        for o in range(self.cls_off[row], self.cls_off[row + 1]):
            x2 = self.cls_next[o]
            if x2 in self.w and self.w[x2] > best_w:
                best, best_w = x2, self.w[x2]
        return best

    def carry(self, h: int, a: int, r: float) -> int:
        """The committed hypothesis ``h`` carried by the model alone while the filter rests:
        its most probable successor of the reward's class (the first of equal ones); -1 if
        it has none."""
        c = self._reward_class(r)
        if c < 0 or h < 0:
            return -1
        row = (c * self.m + a) * len(self.prior) + h
        best, best_p = -1, 0.0
        for o in range(self.cls_off[row], self.cls_off[row + 1]):
            if self.cls_p[o] > best_p:
                best, best_p = self.cls_next[o], self.cls_p[o]
        return best

    def confidence(self, greedy: list[int]) -> float:
        """The gate's measure: the largest mass on one action being the source's greedy one."""
        mass = [self.lam * v for v in self.prior_best]
        for x, bx in self.w.items():
            mass[greedy[x]] += bx
        return max([0.0, *mass])
