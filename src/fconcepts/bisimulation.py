"""The known-model reference of issue 14: bisimulation transfer (Castro and Precup 2010).

Castro and Precup transfer a policy from a source MDP to a target MDP by matching every target
state with its nearest source state in the bisimulation metric of Ferns, Panangaden and Precup
(2004), taken across the two MDPs. Here the source's side is its own empirical model
(:class:`fconcepts.identification.SourceModel`, what the mapping-free conditions read too) and
the target's side is the target's *true* model over its own ids, read from the world: the
reference knows the target's model but not the mapping. The metric is the fixed point of

    d(x, t) = max_a [ c_R |R(x, a) - R(t, a)| + c_T W_d(P(.|x, a), P(.|t, a)) ]

for source states ``x`` and target ids ``t`` (``R`` the expected reward, ``W_d`` the
Kantorovich distance between the two next-state distributions under ``d`` itself), computed by
:func:`fconcepts._kernels.bisimulation.fixed_point`, and :func:`nearest_source` gives the
matching ``argmin_x d(x, t)``. The choices:

- **An ended episode** is one absorbing terminal state on each side, whose every action loops
  on it with reward 0. So ``d(terminal, terminal) = 0`` and ``d(terminal, t)`` is the value
  that a state of reward 0 looping on itself gets against ``t``: ``max_a [c_R |R(t, a)| + c_T
  sum_t' P(t'|t, a) d(terminal, t')]``, ``c_R`` times the optimal discounted value of ``|R|``
  from ``t`` at discount ``c_T``. After an episode ends nothing is received again, which is
  what a state of reward 0 that never leaves gives; the two episodic MDPs become the
  continuing ones that the metric is defined on, and no constant is added.
- **c_T = the case learner's gamma, c_R = 1 - c_T** (Ferns et al.'s normalisation; ``c_T >=
  gamma`` is what their bound ``c_R |V*(x) - V*(t)| <= d(x, t)`` needs). The matching does
  not depend on ``c_R``: the fixed point is linear in it (``W_d`` is positively homogeneous in
  ``d``), so ``c_R`` scales every distance alike.
- **Untried actions**: an action the source never tried in ``x`` has no model there and is left
  out of ``x``'s max; a source state that tried none is 0 from every target id (an empty max)
  and is never matched (:attr:`BisimulationMetric.eligible`).
- **An aliasing target sensor**: the world states of one target id are aggregated uniformly
  (each counts ``1 / n_t``), not by how often the target would visit them.
- **Stopping**: the sweeps stop when the largest change of one is below ``tol`` (or after
  ``max_iter`` sweeps); the fixed point is then within ``c_T / (1 - c_T) * change`` of the
  last sweep everywhere (the map is a ``c_T``-contraction).

The outcome lists of each side are in the world's order, never the target ids' (so a
renumbering of the target's ids only renumbers the columns of ``d``, bit for bit).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from fconcepts._kernels import bisimulation as kbis
from fconcepts._kernels import transport as kot
from fconcepts.errors import require
from fconcepts.source_model import SourceModel

log = logging.getLogger(__name__)

TOL = 1e-6  # the default stopping change (in the units of d: c_R times a reward)
MAX_ITER = 10_000
MAX_BASES_BYTES = 2e9  # the kept transport bases (1.5M problems of 6 x 6: 33 MB in the taxi)


def _side(row: np.ndarray, nxt: np.ndarray, w: np.ndarray, r: np.ndarray, n_rows: int,
          n_next: int) -> kbis.MetricModel:
    """A kernel model from outcomes in their canonical order (grouped by row): outcomes of
    one row with the same next state merged (first appearance kept), weights of 0 dropped,
    the expected reward per row."""
    keep = w > 0.0
    row, nxt, w, r = row[keep], nxt[keep], w[keep], r[keep]
    reward = np.bincount(row, weights=w * r, minlength=n_rows)
    key = row * (n_next + 1) + (nxt + 1)
    uniq, first, inv = np.unique(key, return_index=True, return_inverse=True)
    p = np.bincount(inv.reshape(-1), weights=w, minlength=uniq.size)
    order = np.argsort(first, kind="stable")  # rows stay grouped, each in first-seen order
    uniq, p = uniq[order], p[order]
    off = np.zeros(n_rows + 1, np.int64)
    off[1:] = np.cumsum(np.bincount(uniq // (n_next + 1), minlength=n_rows))
    return kbis.MetricModel(off, np.ascontiguousarray(p, np.float64),
                            (uniq % (n_next + 1) - 1).astype(np.int64),
                            np.ascontiguousarray(reward, np.float64))


def source_side(model: SourceModel) -> kbis.MetricModel:
    """The source's empirical model as the kernel reads it (next states merged per row)."""
    m = model.n_actions
    row = np.repeat(np.arange(model.n_states * m), np.diff(model.off))
    return _side(row, np.asarray(model.next, np.int64), np.asarray(model.p, np.float64),
                 np.asarray(model.r, np.float64), model.n_states * m, model.n_states)


def target_side(world, target_percept: np.ndarray) -> kbis.MetricModel:
    """The target's true model over its own ids, from the world's outcome tables: the world
    states of an id weigh alike (``1 / n_t``); an outcome that ends the episode has next -1."""
    percept = np.asarray(target_percept, np.int64)
    require(percept.shape == (world.n_states,),
            f"target_percept must give one target id per world state ({world.n_states}), got "
            f"shape {percept.shape}")
    require(percept.size > 0 and int(percept.min()) >= 0,
            "target_percept must hold target ids >= 0")
    n_ids = int(percept.max()) + 1
    size = np.bincount(percept, minlength=n_ids)
    require(bool(np.all(size > 0)), f"target ids must be dense from 0: id "
            f"{int(np.argmin(size))} has no world state (renumber the perception)")
    m = world.n_actions
    pair = np.repeat(np.arange(world.n_states * m), np.diff(world.offsets))
    s = pair // m
    row = percept[s] * m + pair % m
    nxt = np.where(world.terminal, -1, percept[world.next_state])
    order = np.lexsort((np.arange(pair.size), s, row))  # by row, then world state, outcome
    w = world.prob / size[percept[s]]
    return _side(row[order], nxt[order], w[order], world.reward[order], n_ids * m, n_ids)


def exact_model_reason(world) -> str | None:
    """Why the reference cannot run on ``world`` (None: it can). It needs the target's true
    model; a world stepped by its own dynamics (Mountain Car's float state) has outcome tables
    that only sample its model."""
    if getattr(world, "stepped_bundle", None) is not None:
        return (f"{world.name} is stepped on a continuous state and its outcome tables are a "
                "sampled model of it, not its true model, which the bisimulation reference "
                "needs")
    return None


@dataclass(frozen=True, eq=False)
class BisimulationMetric:
    """The metric between the source's states and the target's ids, and how it was computed.

    ``d`` (X, T): source state x, target id t; ``to_end`` (X,): ``d(x, terminal)``;
    ``from_end`` (T,): ``d(terminal, t)``; ``eligible`` (X,): the source states that tried an
    action (the others are never matched); ``iterations`` sweeps, the last one's largest
    ``change``, ``converged`` (below ``tol``), ``seconds`` of the fixed point (compilation
    excluded once cached) and ``capped`` transports that reached the pivot cap (0)."""

    d: np.ndarray
    to_end: np.ndarray
    from_end: np.ndarray
    eligible: np.ndarray
    c_r: float
    c_t: float
    tol: float
    iterations: int
    change: float
    converged: bool
    seconds: float
    capped: int = 0

    @property
    def error_bound(self) -> float:
        """How far the fixed point can be from ``d`` (the contraction's bound)."""
        return self.c_t / (1.0 - self.c_t) * self.change

    def nearest_source(self) -> np.ndarray:
        """:func:`nearest_source` of this metric over its eligible source states."""
        return nearest_source(self.d, self.eligible)


def bisimulation_metric(model: SourceModel, world, target_percept: np.ndarray, c_t: float,
                        c_r: float | None = None, tol: float = TOL,
                        max_iter: int = MAX_ITER) -> BisimulationMetric:
    """The bisimulation metric between the source's empirical ``model`` and the target's true
    model (``world`` seen through ``target_percept``), by
    :func:`fconcepts._kernels.bisimulation.fixed_point` from ``d = 0``.

    Parameters
    ----------
    model : SourceModel
        The source's empirical model over its own ids.
    world : FiniteWorld
        The world; its outcome tables are the target's true model (see
        :func:`exact_model_reason`).
    target_percept : ndarray of shape (n_world_states,)
        The target's id of every world state.
    c_t : float
        The weight of the transport term, in (0, 1): the case learner's gamma.
    c_r : float, optional
        The weight of the reward term (default ``1 - c_t``); it scales ``d`` and changes no
        matching.
    tol, max_iter : float, int
        Stop when a sweep changes no pair by ``tol`` or more, or after ``max_iter`` sweeps.
    """
    reason = exact_model_reason(world)
    require(reason is None, f"bisimulation: {reason}")
    require(model.n_actions == world.n_actions, f"the source model has {model.n_actions} "
            f"actions, the world {world.n_actions}: build it from this world's source")
    require(0.0 < c_t < 1.0, f"c_t must lie in (0, 1) (the metric is a contraction only "
            f"then), got {c_t}; the condition uses the learner's gamma: use gamma < 1")
    c_r = 1.0 - c_t if c_r is None else float(c_r)
    require(c_r > 0.0 and np.isfinite(c_r), f"c_r must be a finite number > 0, got {c_r}")
    require(tol > 0.0 and int(max_iter) == max_iter and max_iter >= 1,
            f"need tol > 0 and an integer max_iter >= 1, got tol = {tol}, max_iter = {max_iter}")
    src, tgt = source_side(model), target_side(world, target_percept)
    n_src, n_tgt, m = model.n_states, tgt.reward.size // world.n_actions, world.n_actions
    k = int(max(np.diff(src.off).max(initial=1), np.diff(tgt.off).max(initial=1)))
    d = np.zeros((n_src + 1, n_tgt + 1))
    params = kbis.MetricParams(float(c_r), float(c_t), float(tol), int(max_iter))
    t0 = time.perf_counter()
    n_problems = (n_src + 1) * (n_tgt + 1) * m
    need = n_problems * (2 * k - 1) * 2 if k > 1 else 0
    require(k <= 64 and need <= MAX_BASES_BYTES,
            f"bisimulation: {n_problems} transport problems of up to {k} outcomes a side would "
            f"keep {need / 1e9:.1f} GB of bases (at most {MAX_BASES_BYTES / 1e9:g} GB, 64 "
            "outcomes): this world is too large for the reference")
    it, change, capped = kbis.fixed_point(src, tgt, n_src, n_tgt, m, params, d,
                                          np.zeros_like(d), kot.workspace(k),
                                          kot.bases(n_problems, k))
    seconds = time.perf_counter() - t0
    eligible = np.diff(src.off).reshape(n_src, m).sum(axis=1) > 0
    out = BisimulationMetric(d[:n_src, :n_tgt].copy(), d[:n_src, n_tgt].copy(),
                             d[n_src, :n_tgt].copy(), eligible, c_r, float(c_t), float(tol),
                             int(it), float(change), bool(change < tol), seconds, int(capped))
    log.info("bisimulation: %d x %d pairs, %d sweeps, last change %.3g (tol %g), %.2f s",
             n_src, n_tgt, it, change, tol, seconds)
    if not out.converged:
        log.warning("bisimulation: %d sweeps did not bring the change below %g (last %.3g)",
                    it, tol, change)
    return out


def nearest_source(d: np.ndarray, eligible: np.ndarray | None = None) -> np.ndarray:
    """The matching of Castro and Precup's transfer: for each target id ``t`` (a column of
    ``d``, shape (X, T)), the source state ``argmin_x d(x, t)`` among the ``eligible`` ones
    (default: every row); ties go to the lowest ``x``."""
    d = np.asarray(d, np.float64)
    require(d.ndim == 2 and d.shape[0] >= 1 and d.shape[1] >= 1,
            f"d must be a (source states, target ids) matrix with at least one of each, got "
            f"shape {d.shape}")
    require(not np.isnan(d).any(), "d holds NaN: compute it again (bisimulation_metric)")
    if eligible is None:
        eligible = np.ones(d.shape[0], bool)
    eligible = np.asarray(eligible)
    require(eligible.shape == (d.shape[0],) and eligible.dtype == np.bool_,
            f"eligible must be one bool per source state ({d.shape[0]}), got "
            f"{eligible.dtype} of shape {eligible.shape}")
    require(bool(eligible.any()), "no source state is eligible: the source tried no action "
            "(train it first)")
    return np.argmin(np.where(eligible[:, None], d, np.inf), axis=0).astype(np.int64)


def matched_share(matching: np.ndarray, source_percept: np.ndarray,
                  target_percept: np.ndarray) -> float:
    """The share of world states whose target id the matching maps to their own source id
    (a measurement: it reads the true mapping)."""
    s, t = np.asarray(source_percept), np.asarray(target_percept)
    require(s.shape == t.shape and s.ndim == 1, "source_percept and target_percept must give "
            "one id per world state each")
    return float(np.mean(np.asarray(matching)[t] == s))
