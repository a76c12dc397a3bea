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
states; they are never decision states because entering the goal ends the episode.

Perceptions: ``source`` reads ``(x, y, heading)``; ``target`` reads the 5x5 north-up binary
obstacle matrix centred on the agent (1 = obstacle or outside the grid), whose centre entry
holds the heading code instead (paper: entry (3, 3), 1-based).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from fconcepts.errors import InputError, require
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld

__all__ = [
    "ACTION_NAMES", "FORWARD", "HEADINGS", "TURN_LEFT", "TURN_RIGHT",
    "GridMap", "GridRewards", "gridworld_case", "gridworld_text", "gridworld_world",
    "load_map", "source_perception", "target_perception", "target_view",
]

FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2
ACTION_NAMES = ("forward", "turn left", "turn right")
HEADINGS = ("north", "east", "south", "west")  # clockwise, so turning right is h + 1
ARROWS = "^>v<"
_MOVE = ((-1, 0), (0, 1), (1, 0), (0, -1))  # (drow, dcol) of a forward move per heading
_SYMBOLS = {"#": True, ".": False, "G": False}
VIEW_RADIUS = 2  # the target's view is (2 * VIEW_RADIUS + 1) squared = 5x5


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


@dataclass(frozen=True, eq=False)
class GridMap:
    """A validated grid-world map.

    Parameters
    ----------
    obstacle : ndarray of shape (H, W), bool
        True where a cell is an obstacle.
    goal : tuple of int
        The goal cell as ``(row, col)``.
    name : str
        A label used in reports (the file name for loaded maps).
    """

    obstacle: np.ndarray
    goal: tuple[int, int]
    name: str = "map"

    def __post_init__(self) -> None:
        obs = np.array(self.obstacle, dtype=bool)
        require(obs.ndim == 2 and obs.size >= 1, f"map must be a non-empty 2-d grid, got shape "
                                                 f"{obs.shape}")
        goal = (int(self.goal[0]), int(self.goal[1]))
        require(0 <= goal[0] < obs.shape[0] and 0 <= goal[1] < obs.shape[1] and not obs[goal],
                f"map {self.name!r}: goal {goal} must be a free cell inside the {obs.shape} grid")
        obs.setflags(write=False)
        object.__setattr__(self, "obstacle", obs)
        object.__setattr__(self, "goal", goal)
        _check_reachable(obs, goal, self.name)

    # ------------------------------------------------------------------ parsing
    @classmethod
    def from_text(cls, text: str, name: str = "map") -> GridMap:
        """Parse an ASCII map: ``#`` obstacle, ``.`` free, ``G`` the one goal.

        Trailing whitespace on a line and blank lines before and after the map are ignored.

        Parameters
        ----------
        text : str
            The map, one line per row, north at the top.
        name : str
            A label used in reports and error messages.

        Returns
        -------
        GridMap
        """
        lines = [ln.rstrip() for ln in text.splitlines()]
        while lines and not lines[-1]:
            lines.pop()
        while lines and not lines[0]:
            lines.pop(0)
        require(bool(lines), f"map {name!r} is empty: give rows of '#' (obstacle), '.' (free) "
                             "and one 'G' (goal)")
        width = len(lines[0])
        for r, ln in enumerate(lines):
            require(len(ln) == width, f"map {name!r} is ragged: row {r} has {len(ln)} cells, "
                                      f"row 0 has {width}; all rows must have the same length")
            for c, ch in enumerate(ln):
                require(ch in _SYMBOLS, f"map {name!r}, row {r}, column {c}: unknown character "
                                        f"{ch!r}; use '#' obstacle, '.' free, 'G' goal")
        goals = [(r, c) for r, ln in enumerate(lines) for c, ch in enumerate(ln) if ch == "G"]
        require(len(goals) >= 1, f"map {name!r} has no goal: mark exactly one cell 'G'")
        require(len(goals) == 1, f"map {name!r} has {len(goals)} goals at (row, col) "
                                 f"{', '.join(map(str, goals))}: mark exactly one cell 'G'")
        obstacle = np.array([[_SYMBOLS[ch] for ch in ln] for ln in lines], dtype=bool)
        return cls(obstacle, goals[0], name)

    def to_text(self) -> str:
        """The map as ASCII text (the format :meth:`from_text` reads), one line per row."""
        rows = [["#" if o else "." for o in row] for row in self.obstacle]
        rows[self.goal[0]][self.goal[1]] = "G"
        return "\n".join("".join(row) for row in rows)

    # ------------------------------------------------------------------ state encoding
    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``: number of rows and columns."""
        return (int(self.obstacle.shape[0]), int(self.obstacle.shape[1]))

    @property
    def n_cells(self) -> int:
        """Number of free cells, the goal included."""
        return int((~self.obstacle).sum())

    @property
    def n_states(self) -> int:
        """Number of world states, ``4 * n_cells``."""
        return 4 * self.n_cells

    @cached_property
    def cells(self) -> np.ndarray:
        """The free cells in state order as ``(row, col)``, shape (n_cells, 2)."""
        cells = np.argwhere(~self.obstacle)
        cells.setflags(write=False)
        return cells

    @cached_property
    def cell_index(self) -> np.ndarray:
        """Free-cell number of each cell, -1 at obstacles, shape (H, W), int64."""
        index = np.full(self.shape, -1, dtype=np.int64)
        index[~self.obstacle] = np.arange(self.n_cells)
        index.setflags(write=False)
        return index

    def encode(self, x: int, y: int, heading: int) -> int:
        """World state of the agent at column ``x``, row ``y`` facing ``heading`` (0..3)."""
        H, W = self.shape
        if not (0 <= x < W and 0 <= y < H and 0 <= heading < 4):
            raise InputError(f"(x, y, heading) = ({x}, {y}, {heading}) outside the {W}x{H} "
                             "grid or heading not in 0..3")
        cell = int(self.cell_index[y, x])
        require(cell >= 0, f"cell (x, y) = ({x}, {y}) is an obstacle, not a state")
        return 4 * cell + heading

    def decode(self, s: int) -> tuple[int, int, int]:
        """``(x, y, heading)`` of world state ``s``."""
        if not 0 <= s < self.n_states:
            raise InputError(f"world state {s} out of range [0, {self.n_states})")
        row, col = self.cells[s // 4]
        return int(col), int(row), int(s % 4)

    def goal_states(self) -> np.ndarray:
        """The four world states at the goal cell (headings 0..3), shape (4,)."""
        return 4 * int(self.cell_index[self.goal]) + np.arange(4)

    def is_obstacle(self, row: int, col: int) -> bool:
        """Whether cell ``(row, col)`` is an obstacle or outside the grid."""
        H, W = self.shape
        return not (0 <= row < H and 0 <= col < W) or bool(self.obstacle[row, col])


def _check_reachable(obstacle: np.ndarray, goal: tuple[int, int], name: str = "map") -> None:
    """Require that every free cell can reach the goal (4-neighbour moves)."""
    H, W = obstacle.shape
    require(int((~obstacle).sum()) >= 2,
            f"map {name!r} needs at least one free cell '.' besides the goal")
    seen = np.zeros_like(obstacle)
    seen[goal] = True
    queue = deque([goal])
    while queue:
        r, c = queue.popleft()
        for dr, dc in _MOVE:
            rr, cc = r + dr, c + dc
            if 0 <= rr < H and 0 <= cc < W and not obstacle[rr, cc] and not seen[rr, cc]:
                seen[rr, cc] = True
                queue.append((rr, cc))
    require(int(seen.sum()) > 1, f"map {name!r}: goal at (row, col) = {goal} is enclosed: it "
                                 "has no free neighbour cell; open one of its neighbours")
    cut = np.argwhere(~obstacle & ~seen)
    shown = ", ".join(str((int(r), int(c))) for r, c in cut[:8])
    require(cut.size == 0, f"map {name!r}: {len(cut)} free cells cannot reach the goal, e.g. "
                           f"(row, col) {shown}; make them obstacles '#' or open a path")


def load_map(map_path: str | Path | None = None) -> GridMap:
    """Load a map file, or the package's default map when ``map_path`` is None.

    Parameters
    ----------
    map_path : str or Path, optional
        A text file in the format of :meth:`GridMap.from_text`.

    Returns
    -------
    GridMap
    """
    if map_path is None:
        text = resources.files("fconcepts.worlds").joinpath("maps/default.txt").read_text()
        return GridMap.from_text(text, "default")
    path = Path(map_path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise InputError(f"map file {str(path)!r} not found; give an existing --map file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"map file {str(path)!r} cannot be read as UTF-8 text: {exc}") from exc
    return GridMap.from_text(text, path.name)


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
        dr, dc = _MOVE[h]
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
        non-goal cell and heading.
    """
    grid = load_map() if grid is None else grid
    if isinstance(rewards, str):
        require(rewards == "paper", f"grid-world rewards must be 'paper' or a GridRewards, got "
                                    f"{rewards!r}")
        rewards = GridRewards()
    ns, rw, te = gridworld_tables(grid, rewards)
    start = np.ones(grid.n_states)
    start[grid.goal_states()] = 0.0
    return FiniteWorld.from_deterministic(ns, rw, te, start / start.sum(), noise=noise,
                                          name=f"gridworld[{grid.name}]")


def target_view(grid: GridMap, s: int) -> np.ndarray:
    """The target's 5x5 north-up view of world state ``s``.

    Returns
    -------
    ndarray of shape (5, 5), int64
        Entry ``[i, j]`` is 1 if the cell ``(y - 2 + i, x - 2 + j)`` is an obstacle or outside
        the grid, else 0; the centre ``[2, 2]`` holds the heading (0 N, 1 E, 2 S, 3 W).
    """
    x, y, h = grid.decode(s)
    k = VIEW_RADIUS
    padded = np.pad(grid.obstacle, k, constant_values=True).astype(np.int64)
    view = padded[y:y + 2 * k + 1, x:x + 2 * k + 1].copy()
    view[k, k] = h
    return view


def source_perception(grid: GridMap) -> Perception:
    """The source agent's perception: its configuration ``(x, y, heading)`` (paper 7.1)."""
    readings = np.array([grid.decode(s) for s in range(grid.n_states)], dtype=np.int64)
    return Perception.from_readings(readings, name="source")


def target_perception(grid: GridMap) -> Perception:
    """The target agent's perception: its 5x5 view, see :func:`target_view` (paper 7.1)."""
    readings = np.stack([target_view(grid, s) for s in range(grid.n_states)])
    return Perception.from_readings(readings, name="target")


def gridworld_case(map_path: str | Path | None = None, noise: float = 0.0,
                   rewards: GridRewards | str = "paper"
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

    Returns
    -------
    world : FiniteWorld
    perceptions : dict of str to Perception
        ``{"source": ..., "target": ...}``.
    """
    grid = load_map(map_path)
    world = gridworld_world(grid, noise=noise, rewards=rewards)
    return world, {"source": source_perception(grid), "target": target_perception(grid)}


def gridworld_text(grid: GridMap, s: int | None = None) -> str:
    """The map as text; with ``s``, the agent drawn as an arrow ``^ > v <`` in its cell."""
    rows = [list(line) for line in grid.to_text().splitlines()]
    if s is not None:
        x, y, h = grid.decode(s)
        rows[y][x] = ARROWS[h]
    return "\n".join("".join(r) for r in rows)


# -- the case study (its one registration: fconcepts.cases.BUILTIN names it) -----------------

def _text(state: int | None = None, map_path: str | Path | None = None, **_) -> str:
    return gridworld_text(load_map(map_path), state)


def _draw(path: str | Path, state: int | None = None, map_path: str | Path | None = None,
          **_):
    from fconcepts.worlds.render import save_gridworld_png  # matplotlib only when drawing

    return save_gridworld_png(load_map(map_path), path, state)


def _case():
    from fconcepts.cases import Case, CaseOption

    return Case(
        name="gridworld",
        description="paper 7.1: forward/turn left/turn right to the goal on an ASCII map",
        build=gridworld_case,
        options={"map": CaseOption("grid-world map file ('#' obstacle, '.' free, 'G' goal; "
                                   "default: the package's map)", param="map_path",
                                   kind="path"),
                 "noise": CaseOption("action noise in [0, 1)", kind="float")},
        thresholds=(0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9),
        source_episodes=5000,
        paper_concepts=(274, 219, 159, 88, 36, 16, 12, 5, 3, 1),
        paper_points=None,
        action_names=ACTION_NAMES,
        paper_figure="Fig. 6", paper_table="Table 1",
        text=_text, draw=_draw, concept_figures=True,
        env_id="fconcepts/GridWorld-v0",
    )


CASE = _case()
