"""The abstract hierarchy of functional concepts (SPEC 6; the paper's section 5, eq. 13-15).

Level 0 is the functional points; level 1 is BSAS over them with ``eps_1``; level ``l + 1`` is
BSAS over the concepts of level ``l``, each entering as the point ``(Q_FC, U_FC)`` with weight the
number of states it covers. One level is built per threshold, in order; building stops early only
when a level has a single concept. A level that merges nothing is kept (option: skipped).

Each concept records its children (the "is-a" relation: input rows at level 1, concept ids of the
level below above it), the input rows it covers (``states``) and its weight. Its centre (eq. 11)
is used for all distances; its ``action_values`` equal the centre at level 1 and, above, those of
its most compact child (least mean ``U_FC``, ties within 1e-12 to the lowest id); option: the
centre at every level.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal, NamedTuple

import numpy as np

from fconcepts._kernels.clustering import nearest_concept
from fconcepts._version import __version__
from fconcepts.clustering import DELTA, check_eps, check_options, cluster_points
from fconcepts.errors import InputError, require
from fconcepts.functional import FunctionalPoints, points_from_arrays

ActionValues = Literal["inherit", "centre"]
ACTION_VALUES = ("inherit", "centre")
COMPACT_TIE = 1e-12  # mean U_FC within this of the least one is a tie (SPEC 6)

__all__ = ["ACTION_VALUES", "Concept", "Hierarchy", "HierarchyArrays", "Level",
           "check_thresholds"]


@dataclass(frozen=True, eq=False)
class Concept:
    """One functional concept of one level.

    Parameters
    ----------
    id : int
        Index within its level, ``0..K-1`` in opening order.
    center_q, center_u : ndarray of shape (n_actions,)
        Representative ``<Q_FC, U_FC>`` (eq. 11, 12).
    action_values : ndarray of shape (n_actions,)
        The values a target agent acts on (centre at level 1, inherited above; SPEC 6).
    children : ndarray of shape (n_children,), int64
        Level 1: input rows clustered into it; above: concept ids of the level below. Increasing.
    states : ndarray of shape (n_states,), int64
        Input rows covered (state ids for a Q-table), increasing.
    weight : float
        Total weight of the covered points: the number of states covered when every point has
        weight 1 (always for a Q-table); with given point weights, their sum.
    """

    id: int
    center_q: np.ndarray
    center_u: np.ndarray
    action_values: np.ndarray
    children: np.ndarray
    states: np.ndarray
    weight: float

    def __post_init__(self) -> None:
        # Arrays become read-only (they are views shared with the level's stacked arrays).
        for name, dtype in (("center_q", np.float64), ("center_u", np.float64),
                            ("action_values", np.float64), ("children", np.int64),
                            ("states", np.int64)):
            arr = np.asarray(getattr(self, name), dtype=dtype)
            require(arr.ndim == 1, f"Concept.{name} must be 1-d, got shape {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "id", int(self.id))
        object.__setattr__(self, "weight", float(self.weight))


@dataclass(frozen=True, eq=False)
class Level:
    """The concepts clustered with one threshold.

    Parameters
    ----------
    level : int
        1-based level number.
    eps : float
        Threshold that built it.
    concepts : tuple of Concept
        In id order.
    """

    level: int
    eps: float
    concepts: tuple[Concept, ...] = field(default_factory=tuple)

    @cached_property
    def center_q(self) -> np.ndarray:
        """``Q_FC`` of the concepts, shape (n_concepts, n_actions)."""
        return np.array([c.center_q for c in self.concepts], dtype=np.float64)

    @cached_property
    def center_u(self) -> np.ndarray:
        """``U_FC`` of the concepts, shape (n_concepts, n_actions)."""
        return np.array([c.center_u for c in self.concepts], dtype=np.float64)

    @cached_property
    def action_values(self) -> np.ndarray:
        """``action_values`` of the concepts, shape (n_concepts, n_actions)."""
        return np.array([c.action_values for c in self.concepts], dtype=np.float64)

    @cached_property
    def weights(self) -> np.ndarray:
        """Weights of the concepts, shape (n_concepts,)."""
        return np.array([c.weight for c in self.concepts], dtype=np.float64)

    @property
    def n_concepts(self) -> int:
        """Number of concepts."""
        return len(self.concepts)


class HierarchyArrays(NamedTuple):
    """A hierarchy as flat arrays, the form the transfer kernel reads.

    Attributes
    ----------
    center_q, center_u, action_values : ndarray of shape (N, n_actions), float64
        All concepts of all levels; level ``l`` (1-based) is rows
        ``level_offsets[l-1]:level_offsets[l]``, in concept-id order.
    level_offsets : ndarray of shape (H + 1,), int64
        Row offsets of the levels (``level_offsets[0] == 0``, ``level_offsets[H] == N``).
    top : int
        Row (in these arrays) of the top concept (:meth:`Hierarchy.top_concept`).
    """

    center_q: np.ndarray
    center_u: np.ndarray
    action_values: np.ndarray
    level_offsets: np.ndarray
    top: int


def check_thresholds(thresholds: object) -> tuple[float, ...]:
    """Thresholds as a tuple of floats: non-empty, positive, finite, strictly increasing.

    Raises
    ------
    InputError
        Naming the offending entry.
    """
    if isinstance(thresholds, (str, bytes)) or not hasattr(thresholds, "__iter__"):
        raise InputError(f"thresholds must be a list of numbers such as [0.3, 0.5, 0.7], got "
                         f"{thresholds!r}")
    vals = tuple(float(check_eps(t, f"thresholds must be positive finite numbers: thresholds[{i}]"
                                 )) for i, t in enumerate(thresholds))
    require(len(vals) > 0, "thresholds must not be empty: give one threshold per level, e.g. "
                           "[0.3, 0.5, 0.7]")
    for i in range(1, len(vals)):
        require(vals[i] > vals[i - 1], f"thresholds must be strictly increasing: thresholds[{i}]"
                                       f" = {vals[i]!r} is not above thresholds[{i - 1}] = "
                                       f"{vals[i - 1]!r}")
    return vals


def _as_points(points: object) -> FunctionalPoints:
    if isinstance(points, FunctionalPoints):
        return points
    require(isinstance(points, (tuple, list)) and len(points) in (2, 3),
            "points must be FunctionalPoints or a tuple (q, u) or (q, u, weights)")
    return points_from_arrays(*points)


def _groups(labels: np.ndarray, k: int, values: np.ndarray) -> list[np.ndarray]:
    """``values`` split by ``labels`` into ``k`` groups, each in input order."""
    idx = np.argsort(labels, kind="stable")
    cuts = np.cumsum(np.bincount(labels, minlength=k))[:-1]
    return np.split(values[idx], cuts)


def _presentation(rows: np.ndarray, point_order: Sequence[int], order: str) -> np.ndarray:
    """Point indices in the order of the state ids ``point_order`` (see ``point_order``)."""
    require(order == "given", "point_order needs order='given'")
    where = np.full(int(max(rows.max(), np.max(point_order, initial=0))) + 1, -1, np.int64)
    where[rows] = np.arange(rows.size)
    idx = np.asarray(point_order, dtype=np.int64)
    require(idx.ndim == 1 and bool(np.all(idx >= 0)), "point_order must list state ids >= 0")
    idx = where[idx]
    idx = idx[idx >= 0]
    require(idx.size == rows.size and np.unique(idx).size == rows.size,
            "point_order must list every point's row exactly once")
    return idx


def _most_compact(children: np.ndarray, mean_u: np.ndarray) -> int:
    """The child with the least mean ``U_FC``; means within 1e-12 of it tie to the lowest id."""
    sub = mean_u[children]
    return int(children[sub <= sub.min() + COMPACT_TIE].min())


class Hierarchy:
    """An abstract hierarchy of functional concepts (SPEC 6).

    Build one with :meth:`build`; load one with :func:`fconcepts.concept_files.load`.

    Parameters
    ----------
    levels : sequence of Level
        Levels ``1..H`` in order.
    n_actions : int
        Number of actions ``m``.
    thresholds : sequence of float
        The threshold list the hierarchy was built with.
    metadata : mapping, optional
        Parameters used and the package version (saved with the hierarchy).
    """

    def __init__(self, levels: Sequence[Level], *, n_actions: int, thresholds: Sequence[float],
                 metadata: Mapping[str, Any] | None = None) -> None:
        require(len(levels) >= 1, "a hierarchy needs at least one level")
        for i, lev in enumerate(levels):
            require(lev.level == i + 1, f"levels must be numbered 1..H in order; position {i} "
                                        f"holds level {lev.level}")
            require(lev.n_concepts >= 1, f"level {lev.level} has no concept")
        self.levels: tuple[Level, ...] = tuple(levels)
        self.n_actions = int(n_actions)
        self.thresholds: tuple[float, ...] = tuple(float(t) for t in thresholds)
        self.metadata: dict[str, Any] = dict(metadata or {})

    @classmethod
    def build(cls, points: FunctionalPoints | tuple, thresholds: Sequence[float], *,
              algorithm: str = "bsas", order: str = "given", seed: int | None = None,
              action_values: str = "inherit", concept_uncertainty: str = "spread",
              skip_unmerged: bool = False, max_clusters: int | None = None,
              point_order: Sequence[int] | None = None) -> Hierarchy:
        """Cluster points into levels, one per threshold (SPEC 6).

        Parameters
        ----------
        points : FunctionalPoints or tuple (q, u) or (q, u, weights)
            Level 0. Arrays are taken as given (:func:`fconcepts.functional.points_from_arrays`).
        thresholds : sequence of float
            ``eps_1 < eps_2 < ...``, positive.
        algorithm : {"bsas", "mbsas"}
            Clustering at every level (:class:`fconcepts.clustering.BSAS`).
        order : {"given", "shuffle"}
            Presentation order at every level; ``"shuffle"`` draws one permutation per level
            from a single ``np.random.default_rng(seed)``.
        seed : int, optional
            Seed of the shuffles.
        action_values : {"inherit", "centre"}
            ``"inherit"``: centre at level 1, most compact child's above; ``"centre"``: centre.
        concept_uncertainty : {"spread", "spread+centre"}
            ``U_FC`` of eq. 12, or that plus the eq. 11 centre's uncertainty (SPEC 6).
        skip_unmerged : bool
            Skip a level that merges nothing (as many concepts as the level below, more than
            one) and go on with the next threshold. If every threshold is skipped, the last
            level is kept.
        max_clusters : int, optional
            Cluster cap at every level.
        point_order : sequence of int, optional
            With ``order="given"``: the point rows (state ids) in the order BSAS takes them at
            level 1, instead of row order; rows without a point are skipped, and every point's
            row must appear. The concepts of a source whose ids were renumbered stay the same
            when it is given its readings' order (the evidence issue's relabelled copies).

        Returns
        -------
        Hierarchy
            With ``H = n_levels <= len(thresholds)`` levels.
        """
        eps_list = check_thresholds(thresholds)
        check_options(algorithm=algorithm, order=order, seed=seed, max_clusters=max_clusters,
                      concept_uncertainty=concept_uncertainty)
        require(action_values in ACTION_VALUES,
                f"action_values must be one of {', '.join(ACTION_VALUES)}, got {action_values!r}")
        pts = _as_points(points)
        rng = np.random.default_rng(seed) if order == "shuffle" else None
        first = None if point_order is None else _presentation(pts.rows, point_order, order)
        # The level below, as points: centres, uncertainties, weights, action values.
        q, u, w, av = pts.q, pts.u, pts.weights, pts.q
        point_label = np.arange(pts.n_points, dtype=np.int64)  # point -> concept of level below
        levels: list[Level] = []
        for j, eps in enumerate(eps_list):
            n = q.shape[0]
            perm = rng.permutation(n).astype(np.int64) if rng is not None else np.arange(n)
            if first is not None and not levels:
                perm = first
            labels, cq, cu = cluster_points(q, u, w, perm, eps=eps, algorithm=algorithm,
                                            max_clusters=max_clusters,
                                            concept_uncertainty=concept_uncertainty)
            k = cq.shape[0]
            last_chance = j == len(eps_list) - 1 and not levels
            if skip_unmerged and k == n > 1 and not last_chance:
                continue
            level_no = len(levels) + 1
            below_ids = pts.rows if level_no == 1 else np.arange(n, dtype=np.int64)
            children = _groups(labels, k, below_ids)
            point_label = labels[point_label]
            states = _groups(point_label, k, pts.rows)
            weight = np.bincount(labels, weights=w, minlength=k)
            if level_no == 1 or action_values == "centre":
                new_av = cq
            else:
                mean_u = u.mean(axis=1)
                new_av = np.array([av[_most_compact(ch, mean_u)] for ch in children])
            concepts = tuple(
                Concept(id=c, center_q=cq[c], center_u=cu[c], action_values=new_av[c],
                        children=children[c], states=states[c], weight=float(weight[c]))
                for c in range(k))
            levels.append(Level(level=level_no, eps=eps, concepts=concepts))
            q, u, w, av = cq, cu, weight, new_av
            if k == 1:
                break
        metadata = {
            "algorithm": algorithm, "order": order,
            "seed": None if seed is None else int(seed),
            "action_values": action_values, "concept_uncertainty": concept_uncertainty,
            "skip_unmerged": bool(skip_unmerged),
            "max_clusters": None if max_clusters is None else int(max_clusters), "delta": DELTA,
            "point_order": "rows" if point_order is None else "given",
            "n_points": pts.n_points, "n_input_rows": pts.n_input, "n_dropped": pts.n_dropped,
            "point_weights": "unit" if pts.unit_weights else "given",
            "fconcepts_version": __version__,
        }
        return cls(levels, n_actions=pts.n_actions, thresholds=eps_list, metadata=metadata)

    @property
    def n_levels(self) -> int:
        """Number of levels ``H``."""
        return len(self.levels)

    def level(self, level: int) -> Level:
        """Level ``level`` (1-based)."""
        require(isinstance(level, (int, np.integer)) and 1 <= level <= self.n_levels,
                f"level must be an integer in 1..{self.n_levels}, got {level!r}")
        return self.levels[int(level) - 1]

    def top_concept(self) -> Concept:
        """The top level's concept covering most states (largest weight; ties: lowest id)."""
        top = self.levels[-1]
        return top.concepts[int(np.argmax(top.weights))]

    def nearest(self, level: int, q: object, u: object) -> int:
        """Id of the concept of ``level`` nearest to the point ``(q, u)`` (eq. 14, 15).

        Wraps :func:`fconcepts._kernels.clustering.nearest_concept`; ties go to the lowest id.

        Parameters
        ----------
        level : int
            1-based level.
        q, u : array_like of shape (n_actions,)
            The point (normalised, as :func:`fconcepts.functional.points_from_qtable` gives).

        Returns
        -------
        int
            Concept id within the level.
        """
        lev = self.level(level)
        m = self.n_actions
        qa = np.asarray(q, dtype=np.float64)
        ua = np.asarray(u, dtype=np.float64)
        require(qa.shape == (m,) and ua.shape == (m,),
                f"q and u must have shape ({m},) = (n_actions,), got {qa.shape} and {ua.shape}")
        require(bool(np.all(np.isfinite(qa)) and np.all(np.isfinite(ua)) and np.all(ua >= 0)),
                "q and u must be finite and u >= 0")
        return int(nearest_concept(qa, ua, lev.center_q, lev.center_u))

    def to_arrays(self) -> HierarchyArrays:
        """All levels stacked into :class:`HierarchyArrays` (for the transfer kernel)."""
        sizes = [lev.n_concepts for lev in self.levels]
        offsets = np.zeros(self.n_levels + 1, dtype=np.int64)
        offsets[1:] = np.cumsum(sizes)
        stack = [np.ascontiguousarray(np.concatenate([getattr(lev, f) for lev in self.levels]))
                 for f in ("center_q", "center_u", "action_values")]
        top = int(offsets[-2]) + self.top_concept().id
        return HierarchyArrays(stack[0], stack[1], stack[2], offsets, top)

    def counts(self) -> list[int]:
        """Number of concepts per level, level 1 first."""
        return [lev.n_concepts for lev in self.levels]

    def __repr__(self) -> str:
        return f"Hierarchy(n_levels={self.n_levels}, concepts per level={self.counts()})"
