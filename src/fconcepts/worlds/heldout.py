"""Held-out worlds: Gymnasium's CliffWalking-v1 and FrozenLake-v1 (8x8) as user cases.

These two case studies are **held out** (issue 14, goal 3): no parameter, threshold, option or
method of the project is ever chosen by looking at their transfer results. They are therefore
*not* built-in cases (not in :data:`fconcepts.cases.BUILTIN`, not run by ``fconcepts
reproduce all``); they are named as user cases, through ``module:name``::

    fconcepts compare fconcepts.worlds.heldout:cliffwalking --option sensor=range
    fconcepts worlds show fconcepts.worlds.heldout:frozenlake --state 9

Worlds
------
Gymnasium's tables exactly (Gymnasium 1.4.0), through
:meth:`FiniteWorld.from_gymnasium <fconcepts.worlds.base.FiniteWorld.from_gymnasium>`: every
outcome ``(probability, next state, reward, terminated)`` of ``env.unwrapped.P`` and the
env's start distribution, with the bridge's default success rule (a terminal transition with
the table's largest terminal reward).

``cliffwalking``
    ``gym.make("CliffWalking-v1")`` (not slippery, Gymnasium's default): a 4 x 12 grid, state
    ``s = 12 * row + col``, actions 0 up, 1 right, 2 down, 3 left; start (3, 0) (state 36),
    goal (3, 11) (state 47). Every step pays -1; stepping into the cliff (row 3, columns 1 to
    10) pays -100 and puts the agent back at the start, without ending the episode; entering
    the goal ends it. Success: the goal reached (its one ending). 37 decision states.
``frozenlake``
    ``gym.make("FrozenLake-v1", map_name="8x8")`` (slippery, Gymnasium's default: the chosen
    direction or either perpendicular one, 1/3 each): state ``s = 8 * row + col``, actions
    0 left, 1 down, 2 right, 3 up; start (0, 0), goal (7, 7), ten holes. The goal pays 1 and
    ends the episode; a hole ends it with 0; everything else pays 0. Success: the goal
    reached, not a hole (terminal rewards 0 and 1: the largest is the goal's). 53 decision
    states (every frozen cell).

Gymnasium's time limits (``TimeLimit`` wrappers: FrozenLake-v1 100 steps) are no part of
``P``; the learner's step cap (SPEC 2, 1000 steps) applies as in every case.

Perceptions
-----------
``source`` reads the Gymnasium state index ``s`` itself. ``target`` is one of two sensors of
our making, chosen by the case option ``sensor``. Both read a cell code per grid cell:
0 free (CliffWalking's free cells and its start, FrozenLake's ``F`` and ``S``), 1 danger
(CliffWalking's cliff, FrozenLake's holes ``H``), 2 outside the grid, 3 the goal.

``sensor="local"`` (default), 11 integers (:func:`local_readings`)
    entries 0-8: the 3 x 3 north-up view centred on the agent, row-major (entry ``3 i + j``
    is the cell ``(row - 1 + i, col - 1 + j)``; entry 4 the agent's own cell); entries 9, 10:
    ``(goal_row - row, goal_col - col)``, the offset to the goal. The view alone aliases
    (CliffWalking: 37 decision states, 12 ids, 28 states share 3 ids; FrozenLake: 53 decision
    states, 37 ids, 23 states share 7 ids: open ice looks alike), so the goal offset is added,
    which tells every cell apart.
``sensor="range"``, 8 integers (:func:`range_readings`)
    a range finder in the four compass directions north, east, south, west (in that order,
    whatever the world's action order): per direction the number of free cells the agent
    could cross before the ray meets a non-free cell, and the code of that cell (1 danger,
    2 outside, 3 goal). CliffWalking: the cliff below a cell of row 2 reads (0, 1) south. No
    aliasing on the decision states without anything added (the north and west distances fix
    a CliffWalking cell; on the lake the holes break the rays so that every frozen cell reads
    differently); over all states, CliffWalking's cliff cells of columns 2 to 9 read alike
    (8 states, one id): no agent is ever in them (the cliff's transition goes to the start).

Neither target sensor aliases on the decision states (tested). Since the protocol numbers the
target's ids by a seeded permutation and every result is invariant under it (SPEC 1), two
sensors without aliasing are the same to every method: they give the same runs bit for bit
(the command-line test checks it with ``none``, ``hierarchy`` and ``localisation``). The
option shows that invariance on a world never tuned for; a sensor that aliases (issue 14,
goal 4) is another matter.

Learning parameters: one rule, not tuned per world
--------------------------------------------------
No constant is chosen by looking at any transfer condition's result; each comes from one rule
(docs/worlds.md, "Held-out worlds"), written and applied in
:mod:`fconcepts.worlds.heldout_rules`, whose outputs are the records' numbers (a test checks
it): CliffWalking gamma 0.9, the paper's temperatures, 5,000 source episodes; FrozenLake gamma
0.999, the paper's temperatures times 0.333, 50,000 source episodes.
"""

from __future__ import annotations

from functools import cache

import gymnasium as gym
import numpy as np

from fconcepts.cases import Case, CaseOption
from fconcepts.errors import require
from fconcepts.learning import LearnerConfig
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld
from fconcepts.worlds.gridworld import CASE as _GRIDWORLD

__all__ = [
    "CLIFF_MAP", "CODES", "COMPASS", "DANGER", "FREE", "GOAL", "OUTSIDE", "SENSORS",
    "cell_codes", "cliffwalking", "cliffwalking_case", "frozen_map", "frozenlake",
    "frozenlake_case", "local_readings", "range_readings",
]

#: CliffWalking-v1's 4 x 12 layout, north at the top: ``S`` start, ``C`` cliff, ``G`` goal
#: (Gymnasium draws it from ``_cliff``; the tests check this copy against its ``P``).
CLIFF_MAP = ("............",
             "............",
             "............",
             "SCCCCCCCCCCG")
#: FrozenLake-v1's map (Gymnasium's ``MAPS["8x8"]``).
FROZEN_MAP_NAME = "8x8"
#: Cell codes of the target sensors: free, danger (cliff, hole), outside the grid, the goal.
FREE, DANGER, OUTSIDE, GOAL = 0, 1, 2, 3
CODES = {".": FREE, "S": FREE, "F": FREE, "C": DANGER, "H": DANGER, "G": GOAL}
#: The target sensors (the case option ``sensor``).
SENSORS = ("local", "range")
#: North, east, south, west as (drow, dcol): the range finder's directions, in its order.
COMPASS = ((-1, 0), (0, 1), (1, 0), (0, -1))



# -- sensors ----------------------------------------------------------------------------------

def cell_codes(layout: tuple[str, ...] | list[str]) -> np.ndarray:
    """The cell code (:data:`CODES`) of every cell of a layout, shape (rows, cols)."""
    return np.array([[CODES[ch] for ch in row] for row in layout], dtype=np.int64)


def local_readings(codes: np.ndarray) -> np.ndarray:
    """The ``local`` sensor of every cell, row-major (world state ``s = cols * row + col``).

    Parameters
    ----------
    codes : ndarray of shape (rows, cols)
        The cell codes (:func:`cell_codes`), exactly one goal.

    Returns
    -------
    ndarray of shape (rows * cols, 11), int64
        Entries 0-8 the 3 x 3 north-up view of cell codes centred on the agent (row-major,
        outside the grid :data:`OUTSIDE`), entries 9, 10 ``(goal_row - row, goal_col - col)``.
    """
    n_rows, n_cols = codes.shape
    padded = np.pad(codes, 1, constant_values=OUTSIDE)
    (goal_row,), (goal_col,) = np.nonzero(codes == GOAL)
    row, col = np.divmod(np.arange(n_rows * n_cols), n_cols)
    view = np.stack([padded[row + i, col + j] for i in range(3) for j in range(3)], axis=1)
    return np.column_stack([view, goal_row - row, goal_col - col]).astype(np.int64)


def range_readings(codes: np.ndarray) -> np.ndarray:
    """The ``range`` sensor of every cell, row-major (world state ``s = cols * row + col``).

    Parameters
    ----------
    codes : ndarray of shape (rows, cols)
        The cell codes (:func:`cell_codes`).

    Returns
    -------
    ndarray of shape (rows * cols, 8), int64
        Per direction north, east, south, west: the number of free cells from the agent's
        neighbour on before the first non-free cell, and that cell's code (:data:`DANGER`,
        :data:`OUTSIDE` past the border, or :data:`GOAL`).
    """
    n_rows, n_cols = codes.shape
    out = np.zeros((n_rows * n_cols, 2 * len(COMPASS)), dtype=np.int64)
    for s in range(n_rows * n_cols):
        row, col = divmod(s, n_cols)
        for d, (dr, dc) in enumerate(COMPASS):
            r, c, free = row + dr, col + dc, 0
            while 0 <= r < n_rows and 0 <= c < n_cols and codes[r, c] == FREE:
                r, c, free = r + dr, c + dc, free + 1
            inside = 0 <= r < n_rows and 0 <= c < n_cols
            out[s, 2 * d:2 * d + 2] = free, codes[r, c] if inside else OUTSIDE
    return out


def _perceptions(codes: np.ndarray, sensor: str) -> dict[str, Perception]:
    """The source (the Gymnasium state index) and the chosen target sensor."""
    n = codes.size
    source = Perception.from_readings(np.arange(n, dtype=np.int64)[:, None], name="source")
    readings = local_readings(codes) if sensor == "local" else range_readings(codes)
    return {"source": source, "target": Perception.from_readings(readings, name="target")}


# -- the two worlds ---------------------------------------------------------------------------

def cliffwalking_case(sensor: str = "local") -> tuple[FiniteWorld, dict[str, Perception]]:
    """Gymnasium's CliffWalking-v1 and its perceptions (the ``cliffwalking`` case's build).

    Parameters
    ----------
    sensor : {"local", "range"}
        The target's sensor (module docstring).

    Returns
    -------
    world : FiniteWorld
        ``FiniteWorld.from_gymnasium(gym.make("CliffWalking-v1"))``, named ``cliffwalking``.
    perceptions : dict of str to Perception
        ``{"source": ..., "target": ...}``.
    """
    _check_sensor(sensor)
    world = FiniteWorld.from_gymnasium(gym.make("CliffWalking-v1"), name="cliffwalking")
    return world, _perceptions(cell_codes(CLIFF_MAP), sensor)


@cache
def frozen_map() -> tuple[str, ...]:
    """FrozenLake-v1's 8 x 8 lake as Gymnasium holds it (``env.unwrapped.desc``)."""
    env = gym.make("FrozenLake-v1", map_name=FROZEN_MAP_NAME)
    return tuple("".join(row) for row in env.unwrapped.desc.astype(str))


def frozenlake_case(sensor: str = "local") -> tuple[FiniteWorld, dict[str, Perception]]:
    """Gymnasium's FrozenLake-v1 (8x8, slippery) and its perceptions (the ``frozenlake``
    case's build).

    Parameters
    ----------
    sensor : {"local", "range"}
        The target's sensor (module docstring).

    Returns
    -------
    world : FiniteWorld
        ``FiniteWorld.from_gymnasium(gym.make("FrozenLake-v1", map_name="8x8"))``, named
        ``frozenlake[8x8]``.
    perceptions : dict of str to Perception
        ``{"source": ..., "target": ...}``.
    """
    _check_sensor(sensor)
    env = gym.make("FrozenLake-v1", map_name=FROZEN_MAP_NAME)
    world = FiniteWorld.from_gymnasium(env, name=f"frozenlake[{FROZEN_MAP_NAME}]")
    return world, _perceptions(cell_codes(frozen_map()), sensor)


def _check_sensor(sensor: str) -> None:
    require(sensor in SENSORS, f"sensor must be one of {', '.join(SENSORS)}, got {sensor!r}")


def _text(layout: tuple[str, ...], state: int | None) -> str:
    """The layout, north at the top, the agent as ``@``, and a line naming its cell."""
    rows = [list(r) for r in layout]
    if state is None:
        return "\n".join("".join(r) for r in rows)
    r, c = divmod(int(state), len(rows[0]))
    rows[r][c] = "@"
    return "\n".join(["".join(r) for r in rows] + [f"state {int(state)} = (row {r}, col {c})"])


def _cliff_text(state: int | None = None, **_) -> str:
    """The cliff as text: ``.`` free, ``S`` start, ``C`` cliff, ``G`` goal, ``@`` the agent."""
    return _text(CLIFF_MAP, state)


def _frozen_text(state: int | None = None, **_) -> str:
    """The lake as text: Gymnasium's letters, ``@`` the agent."""
    return _text(frozen_map(), state)


# -- the case records -------------------------------------------------------------------------

_SENSOR_OPTION = CaseOption("the target's sensor: 'local' (3x3 view of cell codes and the "
                            "offset to the goal) or 'range' (free cells and what ends the ray "
                            "north, east, south, west)", choices=SENSORS)
_HELD_OUT = "held out (issue 14): never used to choose anything; not a built-in case"

cliffwalking = Case(
    name="cliffwalking",
    description="Gymnasium's CliffWalking-v1; target: local view + goal offset, or range "
                "finder (" + _HELD_OUT + ")",
    title="the cliff walk",
    build=cliffwalking_case,
    options={"sensor": _SENSOR_OPTION},
    thresholds=_GRIDWORLD.thresholds,
    source_episodes=5_000,
    learner=LearnerConfig(gamma=0.9),  # heldout_rules.rule_learner: the paper's, no warning
    action_names=("up", "right", "down", "left"),
    text=_cliff_text,
)
"""CliffWalking-v1 as a held-out case: never used to choose anything (module docstring)."""

frozenlake = Case(
    name="frozenlake",
    description="Gymnasium's FrozenLake-v1 8x8 (slippery); target: local view + goal offset, "
                "or range finder (" + _HELD_OUT + ")",
    title="the frozen lake (8x8)",
    build=frozenlake_case,
    options={"sensor": _SENSOR_OPTION},
    thresholds=_GRIDWORLD.thresholds,
    source_episodes=50_000,  # heldout_rules.rule_source_episodes: no fewer reaches it
    # heldout_rules.rule_learner: gamma 0.999; the paper's temperatures warn (the largest
    # spread of optimal action values is 0.333 against the lowest temperature 1), so they are
    # multiplied by 0.333
    learner=LearnerConfig(gamma=0.999, tau_scale=0.333, tau_min=0.333),
    action_names=("left", "down", "right", "up"),
    text=_frozen_text,
)
"""FrozenLake-v1 (8x8) as a held-out case: never used to choose anything (module docstring)."""
