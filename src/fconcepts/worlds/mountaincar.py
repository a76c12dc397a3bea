"""Mountain Car (SPEC 9): the car of Gymnasium's ``MountainCar-v0``, a continuous world that
two agents sense through different discretisations (issue 15).

The car moves on the hill ``0.45 sin(3 x) + 0.55`` between positions -1.2 and 0.6, with
velocity in [-0.07, 0.07]. Three actions: 0 push left, 1 no push, 2 push right. Gymnasium's
step: ``v += (a - 1) 0.001 - 0.0025 cos(3 x)``, ``v`` clipped, ``x += v``, ``x`` clipped, and
at the left wall (``x = -1.2``) a leftward ``v`` becomes 0. Reward -1 a step; the episode ends
when ``x >= 0.5`` (and ``v >= 0``, Gymnasium's goal velocity, which always holds then).
Start: ``x`` uniform in [-0.6, -0.4], ``v = 0``.

The kernel steps the float64 state exactly as Gymnasium does (``WORLD_STEPPED`` of
:mod:`fconcepts._kernels.world`; tested against ``env.unwrapped.state`` bit for bit). Its
integer world state is the *cell* of the state in a product grid whose edges are the union of
every sensor's edges and of a fine uniform grid (``model_cells`` per axis): every sensor is
then exactly a table over cells (a :class:`~fconcepts.perception.Perception`), and whatever is
indexed by world states (pi-reuse, oracle-state, advice scoring) reads the cell. The outcome
tables of the :class:`MountainCarWorld` are a *sampled model* of the car on these cells
(``model_samples`` x ``model_samples`` points per cell, each stepped exactly): value
iteration, the optimal actions that score advice and the source's empirical model use it; no
agent is stepped by it. :func:`model_error` measures it against the exact dynamics.

Sensors (:mod:`fconcepts.worlds.mountaincar_sensors`): the source reads a ``source_bins x
source_bins`` grid; the target a 17 x 23 grid shifted by half a cell (``sensor="grid"``, 18 x
24 bins), or the car's height, speed and direction, binned (``sensor="physical"``). Both
alias: one id covers a region of continuous states, and neither process is Markov.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from fconcepts._kernels import bundles as kb
from fconcepts._kernels.mountaincar import sample_transitions
from fconcepts._kernels.world import N_PARAMS, WORLD_STEPPED
from fconcepts.errors import require
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld
from fconcepts.worlds.mountaincar_sensors import (
    MAX_POSITION,
    MAX_SPEED,
    MIN_POSITION,
    AxisSensor,
    grid_edges,
    grid_sensor,
    physical_sensor,
)

# Gymnasium's MountainCarEnv constants, in the order of fconcepts._kernels.world.P_*
FORCE, GRAVITY, GOAL_POSITION, GOAL_VELOCITY = 0.001, 0.0025, 0.5, 0.0
START_LOW, START_HIGH = -0.6, -0.4
PARAMS = np.array([FORCE, GRAVITY, MIN_POSITION, MAX_POSITION, MAX_SPEED, GOAL_POSITION,
                   GOAL_VELOCITY, START_LOW, START_HIGH])
assert PARAMS.size == N_PARAMS
ACTION_NAMES = ("push left", "no push", "push right")
TARGET_SENSORS = ("grid", "physical")
TARGET_GRID = (17, 23)  # the target grid's cells, shifted by half a cell
PHYSICAL = (8, 5)  # height bins, speed bins (times 2 directions)


@dataclass(frozen=True, eq=False)
class MountainCarWorld(FiniteWorld):
    """The car's sampled model over its cells (a :class:`FiniteWorld`), stepped exactly.

    The learner and the roll-outs step it through :meth:`stepped_bundle` (``WORLD_STEPPED``):
    the float64 dynamics; the outcome tables serve value iteration and the source's model.

    Extra parameters
    ----------------
    pos_edges, vel_edges : ndarray of float64
        The inner edges of the cells; cell ``i * (len(vel_edges) + 1) + j``.
    model_samples : int
        Points per cell and axis of the sampled model.
    """

    pos_edges: np.ndarray = None
    vel_edges: np.ndarray = None
    model_samples: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        """Cells along position and velocity."""
        return self.pos_edges.size + 1, self.vel_edges.size + 1

    def stepped_bundle(self) -> kb.World:
        """The kernels' world bundle: the exact dynamics (``WORLD_STEPPED``), the model's
        outcome lists (to count the source's outcomes) and the cell edges."""
        return kb.World(WORLD_STEPPED, int(self.n_actions), self.offsets, self.prob,
                        self.next_state, self.reward, self.terminal, np.cumsum(self.start),
                        self.success_outcomes, PARAMS.copy(), self.pos_edges, self.vel_edges)

    def cell_of(self, position: np.ndarray | float, velocity: np.ndarray | float) -> np.ndarray:
        """The cell (world state) of float states."""
        i = np.searchsorted(self.pos_edges, position, side="right")
        j = np.searchsorted(self.vel_edges, velocity, side="right")
        return i * (self.vel_edges.size + 1) + j

    def cell_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The cells' position and velocity bounds, shapes (n_pos + 1,), (n_vel + 1,)."""
        return (np.concatenate([[MIN_POSITION], self.pos_edges, [MAX_POSITION]]),
                np.concatenate([[-MAX_SPEED], self.vel_edges, [MAX_SPEED]]))

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Each cell's centre (position, velocity), shapes (n_cells,)."""
        bp, bv = self.cell_bounds()
        cp, cv = (bp[:-1] + bp[1:]) / 2, (bv[:-1] + bv[1:]) / 2
        return np.repeat(cp, cv.size), np.tile(cv, cp.size)


def sensors(source_bins: int = 20) -> dict[str, AxisSensor]:
    """Every sensor of the case: ``source`` and the two targets ``grid`` and ``physical``."""
    require(int(source_bins) == source_bins and 2 <= source_bins <= 200,
            f"source_bins must be an integer in [2, 200], got {source_bins}")
    return {"source": grid_sensor(int(source_bins), int(source_bins)),
            "grid": grid_sensor(*TARGET_GRID, shift=0.5),
            "physical": physical_sensor(*PHYSICAL)}


def _union(*edges: np.ndarray) -> np.ndarray:
    return np.unique(np.concatenate(edges))


@lru_cache(maxsize=8)
def mountaincar_world(source_bins: int = 20, model_cells: int = 60, model_samples: int = 4
                      ) -> MountainCarWorld:
    """The car with its cells (every sensor's edges and a ``model_cells`` grid) and its
    sampled model (``model_samples``\\ :sup:`2` points per cell, stepped exactly)."""
    require(int(model_cells) == model_cells and 1 <= model_cells <= 400,
            f"model_cells must be an integer in [1, 400], got {model_cells}")
    require(int(model_samples) == model_samples and 1 <= model_samples <= 16,
            f"model_samples must be an integer in [1, 16], got {model_samples}")
    all_s = sensors(source_bins).values()
    pe = _union(grid_edges(MIN_POSITION, MAX_POSITION, int(model_cells)),
                *[s.pos_edges for s in all_s])
    ve = _union(grid_edges(-MAX_SPEED, MAX_SPEED, int(model_cells)),
                *[s.vel_edges for s in all_s])
    n, m, k = (pe.size + 1) * (ve.size + 1), 3, int(model_samples) ** 2
    nxt = np.zeros((n, m, k), np.int64)
    done = np.zeros((n, m, k), np.bool_)
    sample_transitions(PARAMS, pe, ve, int(model_samples), m, nxt, done)
    # outcomes of (c, a): the distinct (next cell, done) of its points, by frequency
    key = (nxt * 2 + done).reshape(n * m, k)
    key.sort(axis=1)
    new = np.ones((n * m, k), bool)
    new[:, 1:] = key[:, 1:] != key[:, :-1]
    rows, cols = np.nonzero(new)
    counts = np.diff(np.append(cols + rows * k, n * m * k))
    offsets = np.concatenate([[0], np.cumsum(new.sum(axis=1))])
    kk = key[rows, cols]
    start = _start(pe, ve)
    world = MountainCarWorld(n, m, offsets, counts / k, kk // 2, np.full(kk.size, -1.0),
                             (kk % 2).astype(bool), start, "mountaincar", None,
                             "position >= 0.5 reached (the only end)", pe, ve,
                             int(model_samples))
    return world


def _start(pe: np.ndarray, ve: np.ndarray) -> np.ndarray:
    """The start distribution over cells: the share of [-0.6, -0.4] in each, at v = 0."""
    bp = np.concatenate([[MIN_POSITION], pe, [MAX_POSITION]])
    share = np.clip(np.minimum(bp[1:], START_HIGH) - np.maximum(bp[:-1], START_LOW), 0, None)
    j = np.searchsorted(ve, 0.0, side="right")
    start = np.zeros((pe.size + 1, ve.size + 1))
    start[:, j] = share / share.sum()
    return start.reshape(-1)


def perception(world: MountainCarWorld, sensor: AxisSensor) -> Perception:
    """A sensor as a :class:`Perception` over the world's cells (exact: its edges are among
    the cells')."""
    return Perception(sensor.over_cells(world.pos_edges, world.vel_edges), sensor.n_ids,
                      sensor.name)


def mountaincar_case(sensor: str = "grid", source_bins: int = 20, model_cells: int = 60,
                     model_samples: int = 4) -> tuple[MountainCarWorld, dict[str, Perception]]:
    """The Mountain Car case: the world and the source and target perceptions.

    Parameters
    ----------
    sensor : {"grid", "physical"}
        The target's sensor: the 17 x 23 grid shifted by half a cell, or height, speed and
        direction binned.
    source_bins : int
        The source's grid is ``source_bins x source_bins``.
    model_cells, model_samples : int
        The sampled model's fine grid (cells per axis, besides the sensors' edges) and its
        points per cell and axis.
    """
    require(sensor in TARGET_SENSORS, f"sensor must be one of {TARGET_SENSORS}, got {sensor!r}")
    world = mountaincar_world(int(source_bins), int(model_cells), int(model_samples))
    s = sensors(int(source_bins))
    return world, {"source": perception(world, s["source"]),
                   "target": perception(world, s[sensor])}


def model_error(world: MountainCarWorld, n: int = 20000, seed: int = 0) -> dict[str, float]:
    """The sampled model against the exact dynamics, on ``n`` states drawn uniformly over the
    (position, velocity) box and uniform actions: ``covered``, the share of exact transitions
    whose (cell, end) is an outcome of the model's (cell, action); ``mass``, the mean model
    probability of the exact outcome; ``tv``, the mean total-variation distance between the
    model's outcome distribution and one of 64 uniform points of the same cell."""
    from fconcepts._kernels.world import car_step

    rng = np.random.default_rng(seed)
    x = rng.uniform(MIN_POSITION, MAX_POSITION, n)
    v = rng.uniform(-MAX_SPEED, MAX_SPEED, n)
    a = rng.integers(0, 3, n)
    c = world.cell_of(x, v)
    hit = np.zeros(n)
    xs = np.empty(2)
    for i in range(n):
        xs[:] = (x[i], v[i])
        d = car_step(PARAMS, xs, int(a[i]))
        c2 = int(world.cell_of(xs[0], xs[1]))
        j = c[i] * 3 + a[i]
        lo, hi = world.offsets[j], world.offsets[j + 1]
        sel = (world.next_state[lo:hi] == c2) & (world.terminal[lo:hi] == d)
        hit[i] = world.prob[lo:hi][sel].sum()
    tv = _tv_against_fresh(world, rng, min(n, 2000))
    return {"covered": float(np.mean(hit > 0)), "mass": float(hit.mean()), "tv": tv}


def _tv_against_fresh(world: MountainCarWorld, rng: np.random.Generator, n: int) -> float:
    from fconcepts._kernels.world import car_step

    bp, bv = world.cell_bounds()
    cells = rng.integers(0, world.n_states, n)
    acts = rng.integers(0, 3, n)
    xs = np.empty(2)
    out = np.zeros(n)
    for t in range(n):
        i, j = divmod(int(cells[t]), bv.size - 1)
        fresh: dict[tuple[int, bool], float] = {}
        for _ in range(64):
            xs[:] = (rng.uniform(bp[i], bp[i + 1]), rng.uniform(bv[j], bv[j + 1]))
            d = bool(car_step(PARAMS, xs, int(acts[t])))
            key = (int(world.cell_of(xs[0], xs[1])), d)
            fresh[key] = fresh.get(key, 0.0) + 1 / 64
        r = int(cells[t]) * 3 + int(acts[t])
        lo, hi = world.offsets[r], world.offsets[r + 1]
        model = {(int(world.next_state[q]), bool(world.terminal[q])): float(world.prob[q])
                 for q in range(lo, hi)}
        keys = set(model) | set(fresh)
        out[t] = 0.5 * sum(abs(model.get(q, 0.0) - fresh.get(q, 0.0)) for q in keys)
    return float(out.mean())


def model_matrix(world: MountainCarWorld):
    """The model as a sparse matrix of shape (n_cells * 3, n_cells + 1): row ``c * 3 + a``,
    the probability of each next cell, the last column the episode's end."""
    import scipy.sparse as sp

    rows = np.repeat(np.arange(world.n_states * world.n_actions), np.diff(world.offsets))
    cols = np.where(world.terminal, world.n_states, world.next_state)
    return sp.csr_matrix((world.prob, (rows, cols)),
                         shape=(world.n_states * world.n_actions, world.n_states + 1))


# -- the case study (registered in fconcepts.cases.BEYOND_PAPER) -----------------------------

def _car_of(state: int, source_bins: int = 20, model_cells: int = 60, model_samples: int = 4,
            **_) -> tuple[float, float]:
    w = mountaincar_world(int(source_bins), int(model_cells), int(model_samples))
    x, v = w.cell_centres()
    return float(x[state]), float(v[state])


def _text(state: int | None = None, sensor: str = "grid", source_bins: int = 20,
          model_cells: int = 60, model_samples: int = 4) -> str:
    w = mountaincar_world(int(source_bins), int(model_cells), int(model_samples))
    s = sensors(int(source_bins))
    lines = [f"Gymnasium's MountainCar-v0 car: position [-1.2, 0.6], velocity [-0.07, 0.07], "
             f"goal position >= 0.5; {w.shape[0]} x {w.shape[1]} cells (every sensor's edges "
             f"and a {model_cells} x {model_cells} grid), sampled model {model_samples} x "
             f"{model_samples} points per cell",
             f"source sensor: {s['source'].name} ({s['source'].n_ids} ids); target sensor: "
             f"{s[sensor].name} ({s[sensor].n_ids} ids)"]
    if state is not None:
        bp, bv = w.cell_bounds()
        i, j = divmod(int(state), w.shape[1])
        lines.append(f"cell {state}: position [{bp[i]:.4f}, {bp[i + 1]:.4f}), velocity "
                     f"[{bv[j]:.5f}, {bv[j + 1]:.5f})")
    return "\n".join(lines)


def _draw_world(state: int, ax, **kwargs):
    from fconcepts.worlds.mountaincar_render import draw_hill

    return draw_hill(*_car_of(state, **kwargs), ax)


def _draw_view(state: int, ax, sensor: str = "grid", source_bins: int = 20, **kwargs):
    from fconcepts.worlds.mountaincar_render import draw_sensor

    x, v = _car_of(state, source_bins, **kwargs)
    return draw_sensor(sensors(int(source_bins))[sensor], x, v, ax)


def _default_state(source_bins: int = 20, model_cells: int = 60, model_samples: int = 4,
                   **_) -> int:
    w = mountaincar_world(int(source_bins), int(model_cells), int(model_samples))
    return int(w.cell_of(-0.5, 0.0))


def _checks(result, world, perceptions, jobs: int = 1) -> list[str]:
    from fconcepts.worlds.mountaincar_checks import checks

    return checks(result, world, perceptions, jobs)


def _case():
    from fconcepts.cases import Case, CaseOption, Drawing
    from fconcepts.learning import LearnerConfig

    return Case(
        name="mountaincar",
        description="beyond the paper (SPEC 9): Gymnasium's MountainCar-v0 car, two agents "
                    "with different discretisations",
        title="Mountain Car",
        build=mountaincar_case,
        options={"sensor": CaseOption("the target's sensor: 'grid' (17 x 23 shifted by half a "
                                      "cell) or 'physical' (height, speed, direction binned)",
                                      choices=TARGET_SENSORS),
                 "source_bins": CaseOption("the source's grid is source_bins x source_bins",
                                           kind="int"),
                 "model_cells": CaseOption("the sampled model's fine grid, cells per axis",
                                           kind="int"),
                 "model_samples": CaseOption("the sampled model's points per cell and axis",
                                             kind="int")},
        # from about the number of points (289 on development source seed 1) down to one
        thresholds=(0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5,
                    1.0),
        source_episodes=10000,
        # gamma 0.99: a good policy needs 100-170 steps, and 0.9 ** 120 = 3e-6 hides the goal
        # (the source does not learn it at 0.9). max_steps 20000: a learner's first episodes
        # take about 10000 steps, so the paper's cap of 1000 cut all of the first ten (and 36 %
        # of all episodes), and early-episode figures would compare the cap, not learners;
        # 0.1 % are cut at 20000. alpha, K, U0 and the temperature: the paper's. Chosen on
        # development seeds (docs/mountaincar.md).
        learner=LearnerConfig(gamma=0.99, max_steps=20000),
        action_names=ACTION_NAMES,
        text=_text,
        draw=Drawing(world=_draw_world, view=_draw_view, default_state=_default_state),
        concept_figures=True,
        checks=_checks,
    )


CASE = _case()
