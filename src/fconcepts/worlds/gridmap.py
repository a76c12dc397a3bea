"""The grid world's maps: the ASCII format, validation, and the world-state encoding.

A map is rows of ``#`` (obstacle), ``.`` (free) and one ``G`` (goal), north at the top. Every
free cell must reach the goal. World state ``s = 4 * cell + heading``: free cells (the goal
included) numbered in row-major order, heading 0 north, 1 east, 2 south, 3 west; the agent's
position ``(x, y)`` is its column and its row. :mod:`fconcepts.worlds.gridworld` builds the
world on a map.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from fconcepts.errors import InputError, require

__all__ = ["MOVE", "SHIPPED_MAPS", "GridMap", "load_map", "map_file"]

MOVE = ((-1, 0), (0, 1), (1, 0), (0, -1))  # (drow, dcol) of a forward move per heading
_SYMBOLS = {"#": True, ".": False, "G": False}
#: The maps shipped with the package, by name (``--map scattered``, a sweep's ``map``): each is
#: ``maps/<name>.txt`` of :mod:`fconcepts.worlds`.
SHIPPED_MAPS = ("default", "scattered", "large", "scattered20")


def map_file(map_path: str | Path) -> Path:
    """The file a map option names: a shipped map's name (:data:`SHIPPED_MAPS`) unless a file
    of that name exists, else the path itself."""
    name = str(map_path)
    if name in SHIPPED_MAPS and not Path(name).exists():
        return Path(str(resources.files("fconcepts.worlds").joinpath(f"maps/{name}.txt")))
    return Path(map_path)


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
        for dr, dc in MOVE:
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


def load_map(map_path: str | Path | GridMap | None = None) -> GridMap:
    """Load a map file, or the package's default map when ``map_path`` is None.

    Parameters
    ----------
    map_path : str, Path or GridMap, optional
        A text file in the format of :meth:`GridMap.from_text`, or a shipped map's name
        (:func:`map_file`; a GridMap is returned as is).

    Returns
    -------
    GridMap
    """
    if isinstance(map_path, GridMap):
        return map_path
    if map_path is None:
        text = resources.files("fconcepts.worlds").joinpath("maps/default.txt").read_text()
        return GridMap.from_text(text, "default")
    path = map_file(map_path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise InputError(f"map file {str(path)!r} not found; give an existing --map file or a "
                         f"shipped map's name ({', '.join(SHIPPED_MAPS)})") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"map file {str(path)!r} cannot be read as UTF-8 text: {exc}") from exc
    return GridMap.from_text(text, path.name)
