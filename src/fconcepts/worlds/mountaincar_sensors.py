"""The Mountain Car agents' sensors (SPEC 9): discretisations of the continuous state.

A sensor here is *axis-aligned*: it cuts position at sorted inner edges and velocity at
others, and gives each (position bin, velocity bin) an id (:class:`AxisSensor`). The three
kinds of the case study are all of this form:

- :func:`grid_sensor`: a uniform grid over (position, velocity), optionally shifted by a
  fraction of a cell (the source's 20 x 20; the target's 17 x 23 shifted by half a cell);
- :func:`physical_sensor`: the car's height ``0.45 sin(3 x) + 0.55`` (Gymnasium's hill) in
  bins of equal height, its speed ``|v|`` in bins of equal width and its direction of motion
  (``v < 0`` or not). A height bin is a union of position intervals (the hill rises on both
  sides of the valley), so the sensor stores the position edges where the height crosses a
  bin edge and reads position through them: its reading of a float state is an exact float
  comparison, the same in the kernel and in :class:`fconcepts.worlds.mountaincar_env.
  SensorObservation`.

A bin is ``searchsorted(edges, x, side="right")``: the number of edges ``<= x``.

The world's cells (:mod:`fconcepts.worlds.mountaincar`) are the product of the union of every
sensor's edges (and a fine grid), so a sensor is exactly a table over cells
(:meth:`AxisSensor.over_cells`). :func:`relation` and :func:`markov_spread` report how two
sensors' ids relate and how far from Markov a sensor's process is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fconcepts.errors import require

# Gymnasium's MountainCar-v0 bounds
MIN_POSITION, MAX_POSITION, MAX_SPEED = -1.2, 0.6, 0.07


def height(position: np.ndarray | float) -> np.ndarray | float:
    """Gymnasium's hill: ``0.45 sin(3 x) + 0.55``."""
    return np.sin(3 * np.asarray(position)) * 0.45 + 0.55


@dataclass(frozen=True, eq=False)
class AxisSensor:
    """An axis-aligned discretisation of (position, velocity).

    Parameters
    ----------
    name : str
        How reports name it.
    pos_edges, vel_edges : ndarray of shape (n_pos - 1,), (n_vel - 1,), float64
        Sorted inner edges; a state's bins are the numbers of edges ``<=`` its position and
        its velocity.
    ids : ndarray of shape (n_pos, n_vel), int64
        The id of each (position bin, velocity bin); dense ids from 0.
    """

    name: str
    pos_edges: np.ndarray
    vel_edges: np.ndarray
    ids: np.ndarray

    def __post_init__(self) -> None:
        for f in ("pos_edges", "vel_edges"):
            e = np.ascontiguousarray(getattr(self, f), dtype=np.float64)
            require(e.ndim == 1 and bool(np.all(np.diff(e) > 0)),
                    f"sensor {self.name!r}: {f} must be strictly increasing")
            object.__setattr__(self, f, e)
        ids = np.ascontiguousarray(self.ids, dtype=np.int64)
        shape = (self.pos_edges.size + 1, self.vel_edges.size + 1)
        require(ids.shape == shape, f"sensor {self.name!r}: ids must have shape {shape}")
        require(bool(np.array_equal(np.unique(ids), np.arange(ids.max() + 1))),
                f"sensor {self.name!r}: ids must be dense from 0")
        object.__setattr__(self, "ids", ids)

    @property
    def n_ids(self) -> int:
        """Number of ids."""
        return int(self.ids.max()) + 1

    def read(self, position: np.ndarray | float, velocity: np.ndarray | float) -> np.ndarray:
        """The id of float64 states (arrays or scalars)."""
        i = np.searchsorted(self.pos_edges, position, side="right")
        j = np.searchsorted(self.vel_edges, velocity, side="right")
        return self.ids[i, j]

    def over_cells(self, pos_edges: np.ndarray, vel_edges: np.ndarray) -> np.ndarray:
        """The id of each cell of a product grid whose edges include this sensor's, shape
        (n_cells,) in the world's cell order (``i * (len(vel_edges) + 1) + j``)."""
        require(bool(np.all(np.isin(self.pos_edges, pos_edges))
                     and np.all(np.isin(self.vel_edges, vel_edges))),
                f"sensor {self.name!r}: its edges are not among the world's cell edges")
        # a cell's lower corner lies in exactly one bin of the sensor (edges shared)
        lo_p = np.concatenate([[MIN_POSITION], pos_edges])
        lo_v = np.concatenate([[-MAX_SPEED], vel_edges])
        i = np.searchsorted(self.pos_edges, lo_p, side="right")
        j = np.searchsorted(self.vel_edges, lo_v, side="right")
        return self.ids[i[:, None], j[None, :]].reshape(-1)

    def relabelled(self, table: np.ndarray) -> AxisSensor:
        """The same cuts with id ``k`` renamed ``table[k]`` (e.g. the protocol's target-id
        permutation, SPEC 1)."""
        table = np.asarray(table, dtype=np.int64)
        require(table.shape == (self.n_ids,), f"sensor {self.name!r}: a relabelling needs "
                                              f"{self.n_ids} entries, got {table.shape}")
        return AxisSensor(self.name, self.pos_edges, self.vel_edges, table[self.ids])


def _dense(codes: np.ndarray) -> np.ndarray:
    """Codes renumbered 0.. in order of first appearance (row-major)."""
    _, first, inv = np.unique(codes.reshape(-1), return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))
    return rank[inv].reshape(codes.shape)


def grid_edges(lo: float, hi: float, n: int, shift: float = 0.0) -> np.ndarray:
    """Inner edges of ``n`` cells of width ``(hi - lo) / n`` over ``[lo, hi]``, shifted by
    ``shift`` cells (``0 <= shift < 1``); with a shift the first and last bins are the
    shifted grid's cells cut by the bounds (``n + 1`` bins)."""
    require(int(n) == n and n >= 1, f"a grid needs n >= 1 cells, got {n}")
    require(0.0 <= shift < 1.0, f"a grid's shift must lie in [0, 1), got {shift}")
    w = (hi - lo) / n
    k = np.arange(1, n) if shift == 0.0 else np.arange(n)
    return lo + (k + shift) * w


def grid_sensor(n_pos: int, n_vel: int, shift: float = 0.0, name: str | None = None
                ) -> AxisSensor:
    """A uniform grid of ``n_pos x n_vel`` cells over the car's bounds, shifted by ``shift``
    of a cell along both axes (``n_pos + 1`` by ``n_vel + 1`` bins with a shift)."""
    pe = grid_edges(MIN_POSITION, MAX_POSITION, n_pos, shift)
    ve = grid_edges(-MAX_SPEED, MAX_SPEED, n_vel, shift)
    ids = np.arange((pe.size + 1) * (ve.size + 1)).reshape(pe.size + 1, ve.size + 1)
    tag = f" shifted by {shift:g} cell" if shift else ""
    return AxisSensor(name or f"grid {n_pos}x{n_vel}{tag}", pe, ve, ids)


def height_edges(n_height: int) -> tuple[np.ndarray, np.ndarray]:
    """The position edges where the height crosses one of ``n_height - 1`` equally spaced
    levels between its least and largest value on the track, and the height bin of each
    position interval between them."""
    h_lo, h_hi = 0.1, float(max(height(MIN_POSITION), height(MAX_POSITION)))
    levels = h_lo + (h_hi - h_lo) * np.arange(1, n_height) / n_height
    s = (levels - 0.55) / 0.45  # sin(3 x) = s, 3 x in [-3.6, 1.8]
    left = (-np.pi - np.arcsin(s)) / 3  # the left slope, x in [-1.2, -pi / 6]
    right = np.arcsin(s) / 3  # the right slope, x in [-pi / 6, 0.6]
    edges = np.concatenate([left[left > MIN_POSITION], right[right < MAX_POSITION]])
    edges = np.unique(edges)
    mids = np.concatenate([[MIN_POSITION], edges, [MAX_POSITION]])
    mids = (mids[:-1] + mids[1:]) / 2
    return edges, np.searchsorted(levels, height(mids), side="right")


def physical_sensor(n_height: int = 8, n_speed: int = 5, name: str | None = None
                    ) -> AxisSensor:
    """The car's height (``n_height`` bins), its speed ``|v|`` (``n_speed`` bins of width
    ``0.07 / n_speed``) and its direction of motion (``v < 0``, or not)."""
    require(int(n_height) == n_height and n_height >= 1, "n_height must be an integer >= 1")
    require(int(n_speed) == n_speed and n_speed >= 1, "n_speed must be an integer >= 1")
    pe, h_bin = height_edges(int(n_height))
    s = MAX_SPEED * np.arange(1, n_speed) / n_speed
    ve = np.concatenate([-s[::-1], [0.0], s])
    mids = np.concatenate([[-MAX_SPEED], ve, [MAX_SPEED]])
    mids = (mids[:-1] + mids[1:]) / 2
    speed = np.minimum(np.floor(np.abs(mids) / (MAX_SPEED / n_speed)), n_speed - 1)
    left = mids < 0
    codes = (h_bin[:, None] * n_speed + speed[None, :]) * 2 + left[None, :]
    return AxisSensor(name or f"height {n_height} x speed {n_speed} x direction", pe, ve,
                      _dense(codes.astype(np.int64)))


# -- how sensors relate, and how far from Markov they are -------------------------------------

@dataclass(frozen=True)
class Relation:
    """How the ids of sensor ``b`` cover those of sensor ``a`` (cells weighted by visits).

    ``sources_per_id``: for each b id visited, the number of a ids among its visited cells;
    ``mean_sources``: its visit-weighted mean; ``conditional_entropy``: H(a id | b id) in bits,
    visit-weighted (0: every b id lies inside one a id).
    """

    a: str
    b: str
    sources_per_id: np.ndarray
    mean_sources: float
    conditional_entropy: float


def relation(a_cells: np.ndarray, b_cells: np.ndarray, visits: np.ndarray, a: str = "a",
             b: str = "b") -> Relation:
    """How the ids of one sensor cover the other's, over cells weighted by ``visits``.

    Parameters
    ----------
    a_cells, b_cells : ndarray of shape (n_cells,), int64
        Each cell's id by sensor a and by sensor b (:meth:`AxisSensor.over_cells`).
    visits : ndarray of shape (n_cells,)
        The weight of each cell (its visits); unvisited cells are left out.
    a, b : str
        The sensors' names, for the report.
    """
    visits = np.asarray(visits, dtype=np.float64)
    require(visits.shape == a_cells.shape == b_cells.shape,
            "relation: a_cells, b_cells and visits need one entry per cell")
    keep = visits > 0
    require(bool(keep.any()), "relation: no cell has a visit")
    av, bv, w = a_cells[keep], b_cells[keep], visits[keep]
    pairs, inv = np.unique(np.stack([bv, av]), axis=1, return_inverse=True)
    pw = np.bincount(inv.reshape(-1), weights=w)
    b_ids, per = np.unique(pairs[0], return_counts=True)
    bw = np.bincount(bv, weights=w)[b_ids]
    mean = float(np.sum(per * bw) / bw.sum())
    bw_of_pair = np.bincount(bv, weights=w)[pairs[0]]
    p_cond = pw / bw_of_pair
    ent = float(-np.sum(pw / w.sum() * np.log2(p_cond)))
    return Relation(a, b, per, mean, max(ent, 0.0))


def markov_spread(ids: np.ndarray, model_next: np.ndarray, visits: np.ndarray) -> float:
    """How far a sensor's process is from Markov: the visit-weighted mean, over (id,
    action), of the total-variation distance between a cell's next-id distribution and its
    id's (the visit-weighted mixture of its cells'); 0 for a Markov discretisation.

    Parameters
    ----------
    ids : ndarray of shape (n_cells,), int64
        Each cell's id.
    model_next : sparse matrix or ndarray of shape (n_cells * n_actions, n_cells + 1)
        The probability of each next cell of every (cell, action), row ``cell * m + a`` (the
        last column: the episode ends), e.g. :func:`fconcepts.worlds.mountaincar.
        model_matrix`.
    visits : ndarray of shape (n_cells,)
        Cell weights.
    """
    import scipy.sparse as sp

    visits = np.asarray(visits, dtype=np.float64)
    n = ids.shape[0]
    P = sp.csr_matrix(model_next) if not sp.issparse(model_next) else model_next.tocsr()
    m = P.shape[0] // n
    n_ids = int(ids.max()) + 1
    # next-id distributions: columns of next cells summed into ids (the end its own column)
    to_id = sp.csr_matrix((np.ones(n + 1), (np.arange(n + 1), np.append(ids, n_ids))),
                          shape=(n + 1, n_ids + 1))
    Pid = (P @ to_id).toarray().reshape(n, m, n_ids + 1)
    total, weight = 0.0, 0.0
    for a in range(m):
        w = visits
        mix = np.zeros((n_ids, n_ids + 1))
        np.add.at(mix, ids, w[:, None] * Pid[:, a])
        wid = np.bincount(ids, weights=w, minlength=n_ids)
        mix = mix / np.maximum(wid, 1e-300)[:, None]
        tv = 0.5 * np.abs(Pid[:, a] - mix[ids]).sum(axis=1)
        total += float(np.sum(w * tv))
        weight += float(w.sum())
    return total / weight if weight > 0 else 0.0
