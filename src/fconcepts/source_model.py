"""The source's empirical model over its own anonymous states (issue 7): what the source
publishes of its experience beside its concepts, read by the mapping-free identifications
(:mod:`fconcepts.identification`) and the known-model reference
(:mod:`fconcepts.bisimulation`)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fconcepts.errors import require


@dataclass(frozen=True, eq=False)
class SourceModel:
    """The source's empirical model over its own states: outcomes of ``(x, a)`` are entries
    ``off[x * m + a]:off[x * m + a + 1]`` of ``p`` (frequency), ``next`` (source id, -1 when
    the episode ended) and ``r`` (reward); ``visits`` (X, m) counts the tries of each pair;
    ``starts`` (X,), where known, how many of the source's episodes started in each state."""

    n_states: int
    n_actions: int
    off: np.ndarray
    p: np.ndarray
    next: np.ndarray
    r: np.ndarray
    visits: np.ndarray
    starts: np.ndarray | None = None

    @classmethod
    def from_log(cls, x: np.ndarray, a: np.ndarray, x2: np.ndarray, r: np.ndarray,
                 count: np.ndarray, n_states: int, n_actions: int) -> SourceModel:
        """From the source's distinct observed transitions ``(x, a, x2, r)`` and their counts
        (``x2 = -1`` for an ending one)."""
        x, a, x2 = (np.asarray(v, np.int64) for v in (x, a, x2))
        r, count = np.asarray(r, np.float64), np.asarray(count, np.float64)
        keep = count > 0
        x, a, x2, r, count = x[keep], a[keep], x2[keep], r[keep], count[keep]
        row = x * n_actions + a
        order = np.lexsort((r, x2, row))
        row, x2, r, count = row[order], x2[order], r[order], count[order]
        # merge identical (row, x2, r)
        if row.size:
            new = np.ones(row.size, bool)
            new[1:] = (row[1:] != row[:-1]) | (x2[1:] != x2[:-1]) | (r[1:] != r[:-1])
            idx = np.cumsum(new) - 1
            count = np.bincount(idx, weights=count)
            row, x2, r = row[new], x2[new], r[new]
        n_rows = n_states * n_actions
        tot = np.bincount(row, weights=count, minlength=n_rows)
        off = np.zeros(n_rows + 1, np.int64)
        off[1:] = np.cumsum(np.bincount(row, minlength=n_rows))
        p = count / np.where(tot[row] > 0, tot[row], 1.0)
        return cls(int(n_states), int(n_actions), off, p, x2, r,
                   tot.reshape(n_states, n_actions))

    @classmethod
    def from_outcome_counts(cls, world, percept: np.ndarray, counts: np.ndarray,
                            starts: np.ndarray | None = None) -> SourceModel:
        """From the per-outcome counts of the source's learning: outcome ``k`` of world pair
        ``(s, a)`` was seen by the source as ``(percept[s], a) -> (percept[s'_k], r_k)``;
        ``starts``, the source's start counts per own id (``LearningResult.start_counts``)."""
        counts = np.asarray(counts, np.float64)
        require(counts.shape == (world.n_outcomes,),
                f"counts must have one entry per outcome ({world.n_outcomes})")
        m = world.n_actions
        pair = np.repeat(np.arange(world.n_states * m), np.diff(world.offsets))
        percept = np.asarray(percept, np.int64)
        x2 = np.where(world.terminal, -1, percept[world.next_state])
        model = cls.from_log(percept[pair // m], pair % m, x2, world.reward, counts,
                             int(percept.max()) + 1, m)
        if starts is None:
            return model
        starts = np.asarray(starts, np.float64)
        require(starts.shape == (model.n_states,) and bool(np.all(starts >= 0)),
                f"starts must hold one non-negative count per source id ({model.n_states})")
        return replace(model, starts=starts)

    def mean_reward(self) -> tuple[np.ndarray, np.ndarray]:
        """The source's mean immediate reward and its variance per ``(x, a)`` (NaN untried)."""
        n = self.n_states * self.n_actions
        row = np.repeat(np.arange(n), np.diff(self.off))
        mu = np.bincount(row, weights=self.p * self.r, minlength=n)
        sq = np.bincount(row, weights=self.p * self.r ** 2, minlength=n)
        tried = np.diff(self.off) > 0
        mu = np.where(tried, mu, np.nan)
        var = np.where(tried, np.maximum(sq - mu ** 2, 0.0), np.nan)
        return mu.reshape(self.n_states, -1), var.reshape(self.n_states, -1)
