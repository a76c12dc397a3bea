"""The paper's grid world (section 7.1) and its two perceptions.

The agent moves on a grid of free cells and obstacles towards a goal cell (the top-right corner
of the default map). Three actions: 0 forward, 1 turn left 90 degrees, 2 turn right 90
degrees. Rewards (paper): -1 for a move or a turn, -10 for hitting an obstacle or the border
(the agent stays), +100 for reaching the goal, which ends the episode.

World state encoding: the free cells (the goal included) are numbered ``0 .. n_cells-1`` in
row-major order of the map file, and ``s = 4 * cell + heading`` with heading 0 north, 1 east,
2 south, 3 west. The agent's position is ``(x, y)``: ``x`` the column (0 = west edge) and ``y``
the row of the map file (0 = north edge). The four goal states are absorbing (every action
keeps the state, reward 0, terminal), as Gymnasium's toy-text worlds hold their terminal
states; they are never decision states because entering the goal ends the episode. Success
(``FiniteWorld.success_rule``): the goal cell reached, the only way an episode ends.

Perceptions: ``source`` reads ``(x, y, heading)``; ``target`` reads the 5x5 north-up binary
obstacle matrix centred on the agent (1 = obstacle or outside the grid), whose centre entry
holds the heading code instead (paper: entry (3, 3), 1-based).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fconcepts.errors import require
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld
from fconcepts.worlds.gridmap import MOVE, GridMap, load_map
from fconcepts.worlds.gym_env import CaseEnv

__all__ = [
    "ACTION_NAMES", "CASE", "FORWARD", "GOAL_RULE", "HEADINGS", "TURN_LEFT", "TURN_RIGHT",
    "GridMap", "GridRewards", "GridWorldEnv", "default_state", "gridworld_case",
    "gridworld_text", "gridworld_world",
    "load_map", "source_perception", "target_perception", "target_view",
]

FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2
ACTION_NAMES = ("forward", "turn left", "turn right")
HEADINGS = ("north", "east", "south", "west")  # clockwise, so turning right is h + 1
ARROWS = "^>v<"
VIEW_RADIUS = 2  # the target's view is (2 * VIEW_RADIUS + 1) squared = 5x5
#: The grid world's success predicate, as the reports print it.
GOAL_RULE = "the goal cell reached"


@dataclass(frozen=True)
class GridRewards:
    """The grid world's rewards (paper 7.1).

    Parameters
    ----------
    step : float
        Reward of a move or a turn that hits nothing.
    bump : float
        Reward of a forward move into an obstacle or the border; the agent stays.
    goal : float
        Reward of the move that enters the goal and ends the episode.
    """

    step: float = -1.0
    bump: float = -10.0
    goal: float = 100.0



def gridworld_tables(grid: GridMap, rewards: GridRewards = GridRewards()
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic tables of the grid world.

    Parameters
    ----------
    grid : GridMap
        The map.
    rewards : GridRewards
        The rewards.

    Returns
    -------
    next_state : ndarray of shape (S, 3), int64
    reward : ndarray of shape (S, 3), float64
    terminal : ndarray of shape (S, 3), bool
    """
    S = grid.n_states
    ns = np.zeros((S, 3), dtype=np.int64)
    rw = np.full((S, 3), rewards.step, dtype=np.float64)
    te = np.zeros((S, 3), dtype=bool)
    goal_cell = grid.goal
    for s in range(S):
        x, y, h = grid.decode(s)
        if (y, x) == goal_cell:  # absorbing: entering the goal already ended the episode
            ns[s], rw[s], te[s] = s, 0.0, True
            continue
        ns[s, TURN_LEFT] = s - h + (h + 3) % 4
        ns[s, TURN_RIGHT] = s - h + (h + 1) % 4
        dr, dc = MOVE[h]
        row, col = y + dr, x + dc
        if grid.is_obstacle(row, col):
            ns[s, FORWARD], rw[s, FORWARD] = s, rewards.bump
        else:
            ns[s, FORWARD] = grid.encode(col, row, h)
            if (row, col) == goal_cell:
                rw[s, FORWARD], te[s, FORWARD] = rewards.goal, True
    return ns, rw, te


def gridworld_world(grid: GridMap | None = None, noise: float = 0.0,
                    rewards: GridRewards | str = "paper") -> FiniteWorld:
    """The grid world as a :class:`FiniteWorld`.

    Parameters
    ----------
    grid : GridMap, optional
        The map; the package's default map by default.
    noise : float
        Action noise in [0, 1): the executed action is, with this probability, one of the two
        other actions chosen uniformly (SPEC 1). The paper's grid world is deterministic (0).
    rewards : GridRewards or "paper"
        The rewards; ``"paper"`` (default) is ``GridRewards()``.

    Returns
    -------
    FiniteWorld
        ``4 * n_cells`` states, 3 actions; the start distribution is uniform over every free
        non-goal cell and heading. Its success predicate (``success_rule``
        :data:`GOAL_RULE`): a terminal outcome into the goal cell's states, which is every
        terminal outcome.
    """
    grid = load_map() if grid is None else grid
    if isinstance(rewards, str):
        require(rewards == "paper", f"grid-world rewards must be 'paper' or a GridRewards, got "
                                    f"{rewards!r}")
        rewards = GridRewards()
    ns, rw, te = gridworld_tables(grid, rewards)
    start = np.ones(grid.n_states)
    start[grid.goal_states()] = 0.0
    world = FiniteWorld.from_deterministic(ns, rw, te, start / start.sum(), noise=noise,
                                           name=f"gridworld[{grid.name}]")
    return world.with_goal(grid.goal_states(), GOAL_RULE)


#: The target's sensors (case option ``sensor``): the paper's 5x5 view (no aliasing on the
#: shipped maps), and a 3x3 view that aliases (issue 14: how the identification degrades).
TARGET_SENSORS = {"5x5": VIEW_RADIUS, "3x3": 1}


def target_view(grid: GridMap, s: int, radius: int = VIEW_RADIUS) -> np.ndarray:
    """The target's north-up view of world state ``s``, 5x5 by default (``radius`` 2).

    Returns
    -------
    ndarray of shape (2 radius + 1, 2 radius + 1), int64
        Entry ``[i, j]`` is 1 if the cell ``(y - radius + i, x - radius + j)`` is an obstacle
        or outside the grid, else 0; the centre holds the heading (0 N, 1 E, 2 S, 3 W).
    """
    x, y, h = grid.decode(s)
    k = radius
    padded = np.pad(grid.obstacle, k, constant_values=True).astype(np.int64)
    view = padded[y:y + 2 * k + 1, x:x + 2 * k + 1].copy()
    view[k, k] = h
    return view


def source_perception(grid: GridMap) -> Perception:
    """The source agent's perception: its configuration ``(x, y, heading)`` (paper 7.1)."""
    readings = np.array([grid.decode(s) for s in range(grid.n_states)], dtype=np.int64)
    return Perception.from_readings(readings, name="source")


def target_perception(grid: GridMap, sensor: str = "5x5") -> Perception:
    """The target agent's perception: its view, see :func:`target_view`; ``sensor`` one of
    :data:`TARGET_SENSORS` ("5x5": paper 7.1; "3x3": a smaller view, which aliases)."""
    require(sensor in TARGET_SENSORS, f"unknown grid-world sensor {sensor!r}; choose one of "
                                      f"{', '.join(TARGET_SENSORS)}")
    r = TARGET_SENSORS[sensor]
    readings = np.stack([target_view(grid, s, r) for s in range(grid.n_states)])
    return Perception.from_readings(readings, name="target")


def gridworld_case(map_path: str | Path | None = None, noise: float = 0.0,
                   rewards: GridRewards | str = "paper", sensor: str = "5x5"
                   ) -> tuple[FiniteWorld, dict[str, Perception]]:
    """The grid-world case study: the world and the source and target perceptions.

    Parameters
    ----------
    map_path : str or Path, optional
        A map file; the package's default map by default.
    noise : float
        Action noise, see :func:`gridworld_world`.
    rewards : GridRewards or "paper"
        The rewards, see :func:`gridworld_world`.
    sensor : {"5x5", "3x3"}
        The target's view (:data:`TARGET_SENSORS`); "3x3" aliases.

    Returns
    -------
    world : FiniteWorld
    perceptions : dict of str to Perception
        ``{"source": ..., "target": ...}``.
    """
    grid = load_map(map_path)
    world = gridworld_world(grid, noise=noise, rewards=rewards)
    return world, {"source": source_perception(grid),
                   "target": target_perception(grid, sensor)}


def gridworld_text(grid: GridMap, s: int | None = None) -> str:
    """The map as text; with ``s``, the agent drawn as an arrow ``^ > v <`` in its cell."""
    rows = [list(line) for line in grid.to_text().splitlines()]
    if s is not None:
        x, y, h = grid.decode(s)
        rows[y][x] = ARROWS[h]
    return "\n".join("".join(r) for r in rows)


def default_state(grid: GridMap) -> int:
    """The state a picture shows when none is chosen: the first free cell of the lowest row,
    facing north."""
    free = [(int(r), int(c)) for r, c in grid.cells if (r, c) != grid.goal]
    lowest = max(r for r, _ in free)
    col = min(c for r, c in free if r == lowest)
    return grid.encode(col, lowest, 0)


# -- the case study (its one registration: fconcepts.cases.BUILTIN names it) -----------------

def _text(state: int | None = None, map_path: str | Path | None = None, **_) -> str:
    """The map, a line on its size and goal, and the agent's position and heading."""
    grid = load_map(map_path)
    (H, W), (gr, gc) = grid.shape, grid.goal
    lines = [gridworld_text(grid, state), f"map {grid.name!r} ({H} rows x {W} columns, "
             f"{grid.n_cells} free cells, goal at (x, y) = ({gc}, {gr}))"]
    if state is not None:
        x, y, h = grid.decode(state)
        lines.append(f"x={x} y={y} heading={HEADINGS[h]}")
    return "\n".join(lines)


def _draw_world(state: int, ax, map_path: str | Path | None = None, **_):
    from fconcepts.worlds.render import draw_gridworld  # matplotlib only when drawing

    return draw_gridworld(load_map(map_path), state, ax)


def _draw_view(state: int, ax, map_path: str | Path | None = None, **_):
    from fconcepts.worlds.render import draw_gridworld_view  # matplotlib only when drawing

    return draw_gridworld_view(load_map(map_path), state, ax)


def _case():
    from fconcepts.cases import Case, CaseOption, Drawing

    return Case(
        name="gridworld",
        description="paper 7.1: forward/turn left/turn right to the goal on an ASCII map",
        title="the grid world",
        build=gridworld_case,
        options={"map": CaseOption("grid-world map file ('#' obstacle, '.' free, 'G' goal), "
                                   "or a shipped map: default, scattered, large, scattered20 "
                                   "(default: the package's map)", param="map_path",
                                   kind="path"),
                 "noise": CaseOption("action noise in [0, 1)", kind="float"),
                 "rewards": CaseOption("reward preset ('paper'; from Python also a "
                                       "GridRewards)"),
                 "sensor": CaseOption("the target's view: '5x5' (paper 7.1) or '3x3' (it "
                                      "aliases)", choices=tuple(TARGET_SENSORS))},
        thresholds=(0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9),
        source_episodes=5000,
        paper_concepts=(274, 219, 159, 88, 36, 16, 12, 5, 3, 1),
        paper_points=None,
        action_names=ACTION_NAMES,
        paper_figure="Fig. 6", paper_table="Table 1",
        text=_text,
        draw=Drawing(world=_draw_world, view=_draw_view,
                     default_state=lambda map_path=None, **_: default_state(load_map(map_path))),
        concept_figures=True,
        env_id="fconcepts/GridWorld-v0",
        env_entry_point="fconcepts.worlds.gridworld:GridWorldEnv",
    )


CASE = _case()


class GridWorldEnv(CaseEnv):
    """The paper's grid world (section 7.1).

    ## Description
    The agent walks a grid with obstacles to the goal cell (top-right corner of the default
    map, which is shipped in ``fconcepts/worlds/maps/default.txt``). Maps are ASCII files:
    ``#`` obstacle, ``.`` free, ``G`` goal.

    ## Action Space
    ``Discrete(3)``: 0 forward, 1 turn left 90 degrees, 2 turn right 90 degrees.

    ## Observation Space
    World state ``s = 4 * cell + heading`` (free cells numbered row-major, heading 0 north,
    1 east, 2 south, 3 west). The observation depends on ``perception``: ``"target"`` (default)
    is the 5x5 north-up obstacle matrix centred on the agent (1 = obstacle or outside the grid)
    with the heading in its centre; ``"source"`` is ``(x, y, heading)``. With
    ``observation="id"`` (default) the agent's dense id, ``Discrete(n_ids)``; with
    ``observation="reading"`` the matrix itself, ``Box(0, 3, (5, 5), int64)`` (or
    ``Box(0, max(H, W) - 1, (3,), int64)`` for the source).

    ## Starting State
    Uniform over every free non-goal cell and every heading.

    ## Rewards
    -1 for a move or a turn, -10 for moving into an obstacle or the border (the agent stays),
    +100 for entering the goal.

    ## Episode End
    Termination: the agent enters the goal. Truncation: 1000 steps (registration).

    ## Arguments
    ``gym.make("fconcepts/GridWorld-v0", map_path=None, perception="target",
    observation="id", noise=0.0, render_mode=None)``; ``noise`` is the probability that one
    of the two other actions (uniformly) is executed instead of the chosen one. ``None`` takes
    the case's default (:data:`CASE`); ``map`` is accepted for ``map_path``.

    ## References
    M. Nili Ahmadabadi, A. Mousavi et al., "Hierarchical functional concepts for knowledge
    transfer among reinforcement learning agents", Iranian Journal of Fuzzy Systems 12(5),
    2015, section 7.1 and Fig. 3.

    ## Version History
    * v0: Initial version.
    """

    def __init__(self, render_mode: str | None = None, map_path: str | Path | None = None,
                 perception: str = "target", observation: str = "id",
                 noise: float | None = None, **options) -> None:
        super().__init__(CASE, render_mode, perception, observation, map_path=map_path,
                         noise=noise, **options)
        self.grid = load_map(self.build_kwargs["map_path"])
