"""Perceptions: what an agent senses of the world's state (SPEC 1).

All agents of one experiment live in the same :class:`~fconcepts.worlds.base.FiniteWorld`;
they differ only in their perception, the paper's sampling ``P -> S``: a map ``percept`` from
world states to the agent's own dense state ids. Two world states with one id are
*perceptually aliased*; :meth:`Perception.aliasing` measures and reports it, since the paper's
perceptions are chosen so that there is none.

A perception is usually built from a per-state sensor reading (a tuple or an array of numbers)
with :meth:`Perception.from_readings`: equal readings get equal ids, and ids are numbered in
order of first appearance over the world states, so they are dense and deterministic.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from fconcepts.errors import InputError, require

if TYPE_CHECKING:  # the worlds package imports this module; avoid the cycle at run time
    from fconcepts.worlds.base import FiniteWorld

__all__ = ["AliasingReport", "Perception", "check_permutation", "decision_states"]


@dataclass(frozen=True)
class AliasingReport:
    """Which world states share an agent id.

    Parameters
    ----------
    name : str
        Name of the perception reported on.
    n_states : int
        Number of world states considered.
    n_ids : int
        Number of distinct agent ids among them.
    groups : dict of int to tuple of int
        For every aliased id (seen in more than one considered world state), the sorted world
        states that share it. Empty when the perception has no aliasing.
    """

    name: str
    n_states: int
    n_ids: int
    groups: dict[int, tuple[int, ...]] = field(default_factory=dict)

    @property
    def n_aliased_ids(self) -> int:
        """Number of ids shared by more than one world state."""
        return len(self.groups)

    @property
    def n_aliased_states(self) -> int:
        """Number of world states whose id is shared with another world state."""
        return sum(len(g) for g in self.groups.values())

    @property
    def has_aliasing(self) -> bool:
        """Whether any two considered world states share an id."""
        return bool(self.groups)

    def __str__(self) -> str:
        head = (f"perception {self.name!r}: {self.n_states} world states -> {self.n_ids} ids; ")
        if not self.groups:
            return head + "no aliasing"
        lines = [head + f"{self.n_aliased_ids} aliased ids covering {self.n_aliased_states} "
                 "world states"]
        shown = sorted(self.groups.items())
        for pid, states in shown[:20]:
            lines.append(f"  id {pid}: world states {', '.join(map(str, states))}")
        if len(shown) > 20:
            lines.append(f"  ... and {len(shown) - 20} more aliased ids")
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class Perception:
    """An agent's perception: world state -> the agent's own dense state id.

    Parameters
    ----------
    percept : ndarray of shape (S,), int64
        ``percept[s]`` is the agent's id of world state ``s``; every id in ``[0, n_ids)`` occurs.
    n_ids : int
        Number of the agent's state ids.
    name : str
        A label used in reports.
    readings : ndarray of shape (S, ...), optional
        The raw sensor reading of every world state, from which ``percept`` was derived.
        Equal readings must have equal ids.
    """

    percept: np.ndarray
    n_ids: int
    name: str = "perception"
    readings: np.ndarray | None = None

    def __post_init__(self) -> None:
        pc = np.asarray(self.percept)
        require(pc.ndim == 1 and pc.size >= 1,
                f"percept must have shape (n_states,) with n_states >= 1, got {pc.shape}")
        require(np.issubdtype(pc.dtype, np.integer),
                f"percept must hold integer ids, got dtype {pc.dtype}")
        pc = np.ascontiguousarray(pc, dtype=np.int64)
        n = int(self.n_ids)
        require(n >= 1, f"n_ids must be at least 1, got {n}")
        require(bool(np.all((pc >= 0) & (pc < n))),
                f"percept ids must lie in [0, n_ids) = [0, {n}); got range "
                f"[{int(pc.min())}, {int(pc.max())}]")
        missing = np.setdiff1d(np.arange(n), pc)
        require(missing.size == 0, f"percept ids must be dense: ids {missing[:5].tolist()} of "
                                   f"[0, {n}) never occur; renumber them or lower n_ids")
        pc.setflags(write=False)
        object.__setattr__(self, "percept", pc)
        object.__setattr__(self, "n_ids", n)
        if self.readings is not None:
            rd = np.ascontiguousarray(self.readings)
            require(rd.ndim >= 1 and rd.shape[0] == pc.size,
                    f"readings must have one row per world state ({pc.size}), got {rd.shape}")
            _, group = np.unique(rd.reshape(pc.size, -1), axis=0, return_inverse=True)
            pairs = np.unique(np.stack([group.reshape(-1), pc]), axis=1)
            require(pairs.shape[1] == int(group.max()) + 1,
                    "readings and percept disagree: equal readings must have equal ids")
            rd.setflags(write=False)
            object.__setattr__(self, "readings", rd)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_readings(cls, readings: np.ndarray | Sequence[Sequence[float] | np.ndarray],
                      name: str = "perception") -> Perception:
        """Build a perception from one sensor reading per world state.

        Parameters
        ----------
        readings : array_like of shape (S, ...) or sequence of S tuples or arrays
            The reading of each world state; all readings must be numeric, finite and of one
            shape (a scalar reading is allowed).
        name : str
            A label used in reports.

        Returns
        -------
        Perception
            Equal readings share an id; ids are numbered 0, 1, ... in order of first appearance
            over world states 0, 1, ..., S-1.
        """
        rd = _as_reading_array(readings)
        flat = rd.reshape(rd.shape[0], -1)
        _, first, inverse = np.unique(flat, axis=0, return_index=True, return_inverse=True)
        # np.unique numbers rows in sorted order; renumber by first appearance instead.
        rank = np.empty(first.size, dtype=np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(first.size)
        return cls(rank[inverse.reshape(-1)], int(first.size), name, rd)

    def relabelled(self, ids: np.ndarray | Sequence[int] | None = None,
                   states: np.ndarray | Sequence[int] | None = None) -> Perception:
        """The same sensor with its ids renumbered and/or on a world whose states are renumbered.

        Parameters
        ----------
        ids : array_like of shape (n_ids,), optional
            A permutation of ``0..n_ids-1``: old id ``i`` becomes ``ids[i]``.
        states : array_like of shape (S,), optional
            A permutation of the world's states (:meth:`FiniteWorld.relabelled`): old world
            state ``s`` is new world state ``states[s]``, and keeps its reading and id.

        Returns
        -------
        Perception
            ``new.percept[states[s]] == ids[old.percept[s]]``; the aliasing is unchanged.
        """
        pc, rd = self.percept, self.readings
        if ids is not None:
            pc = check_permutation(ids, self.n_ids, "ids")[pc]
        if states is not None:
            perm = check_permutation(states, self.n_states, "states")
            moved = np.empty_like(pc)
            moved[perm] = pc
            pc = moved
            if rd is not None:
                rd_moved = np.empty_like(rd)
                rd_moved[perm] = rd
                rd = rd_moved
        return Perception(pc, self.n_ids, self.name, rd)

    # ------------------------------------------------------------------ views
    @property
    def n_states(self) -> int:
        """Number of world states ``S`` the perception is defined on."""
        return int(self.percept.size)

    def reading(self, s: int) -> np.ndarray:
        """The raw sensor reading of world state ``s`` (shape ``readings.shape[1:]``)."""
        require(self.readings is not None,
                f"perception {self.name!r} was built without readings; use Perception."
                "from_readings to keep them")
        if not 0 <= s < self.n_states:
            raise InputError(f"world state {s} out of range [0, {self.n_states})")
        return self.readings[s]  # type: ignore[index]

    def states_of(self, pid: int) -> np.ndarray:
        """World states that the agent sees as id ``pid``, shape (k,)."""
        if not 0 <= pid < self.n_ids:
            raise InputError(f"agent id {pid} out of range [0, {self.n_ids})")
        return np.flatnonzero(self.percept == pid)

    def aliasing(self, states: np.ndarray | Sequence[int] | None = None) -> AliasingReport:
        """Report which world states share an agent id.

        Parameters
        ----------
        states : array_like of shape (k,), optional
            Only these world states are considered (e.g. :func:`decision_states`, the states an
            agent can act in); all world states by default.

        Returns
        -------
        AliasingReport
            The aliased ids and the world states sharing each.
        """
        if states is None:
            sel = np.arange(self.n_states)
        else:
            sel = np.unique(np.asarray(states, dtype=np.int64))
            require(sel.size >= 1 and sel[0] >= 0 and sel[-1] < self.n_states,
                    f"states must be world states in [0, {self.n_states})")
        ids = self.percept[sel]
        order = np.argsort(ids, kind="stable")
        uniq, starts, counts = np.unique(ids[order], return_index=True, return_counts=True)
        groups = {int(pid): tuple(int(s) for s in np.sort(sel[order[b:b + c]]))
                  for pid, b, c in zip(uniq, starts, counts, strict=True) if c > 1}
        return AliasingReport(self.name, int(sel.size), int(uniq.size), groups)


def check_permutation(perm: np.ndarray | Sequence[int], n: int, name: str) -> np.ndarray:
    """``perm`` as an int64 array, checked to be a permutation of ``0..n-1``."""
    p = np.asarray(perm)
    require(p.shape == (n,) and np.issubdtype(p.dtype, np.integer)
            and bool(np.array_equal(np.sort(p), np.arange(n))),
            f"{name} must be a permutation of 0..{n - 1}, got shape {p.shape}")
    return p.astype(np.int64)


def _as_reading_array(readings: np.ndarray | Sequence[Sequence[float] | np.ndarray]) -> np.ndarray:
    """Stack per-state readings into one numeric array of shape (S, ...)."""
    try:
        rd = np.asarray(readings)
        if rd.dtype == object:
            raise ValueError
    except ValueError as exc:  # ragged sequences
        raise InputError("readings must all have the same shape (one tuple or array of "
                         "numbers per world state)") from exc
    require(rd.ndim >= 1 and rd.shape[0] >= 1, "readings must list at least one world state")
    require(np.issubdtype(rd.dtype, np.number) or rd.dtype == np.bool_,
            f"readings must be numeric, got dtype {rd.dtype}")
    if rd.dtype == np.bool_:
        rd = rd.astype(np.int64)
    require(bool(np.all(np.isfinite(rd))), "readings must be finite (no NaN or inf)")
    if np.issubdtype(rd.dtype, np.floating):
        rd = rd + 0.0  # -0.0 -> 0.0, so that equal readings compare equal bytewise
    return rd


def decision_states(world: FiniteWorld) -> np.ndarray:
    """World states an agent can act in: reachable from the start distribution.

    A state counts when it has positive start probability, or is the next state of a
    non-terminal outcome with positive probability of a state that counts. States only entered
    by terminal outcomes (e.g. the grid world's goal, the taxi after delivery) are left out.

    Parameters
    ----------
    world : FiniteWorld
        The world.

    Returns
    -------
    ndarray of shape (k,), int64
        The decision states, sorted.
    """
    S, m = world.n_states, world.n_actions
    seen = np.zeros(S, dtype=bool)
    frontier = deque(int(s) for s in np.flatnonzero(world.start > 0))
    seen[list(frontier)] = True
    live = (~world.terminal) & (world.prob > 0)
    while frontier:
        s = frontier.popleft()
        lo, hi = int(world.offsets[s * m]), int(world.offsets[(s + 1) * m])
        for s2 in np.unique(world.next_state[lo:hi][live[lo:hi]]):
            if not seen[s2]:
                seen[s2] = True
                frontier.append(int(s2))
    return np.flatnonzero(seen)
