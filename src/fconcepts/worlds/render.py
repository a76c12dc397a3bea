"""Pictures of the case studies (paper Fig. 3 and Fig. 7) and of the target's view.

A case's record says how it is drawn (``Case.draw``, a :class:`fconcepts.cases.Drawing`);
:func:`world_figure`, :func:`save_world_png`, :func:`world_rgb`, :func:`default_state` and
:func:`draw_target_view` lay out any case's drawing. The drawing functions of the paper's two
cases are here (:func:`draw_gridworld`, :func:`draw_gridworld_view`, :func:`draw_taxi`,
:func:`draw_taxi_view`), chosen through their records.

Everything is drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never
through ``pyplot``, so that no global backend or figure state is touched. Drawing functions
take ``ax=None`` (a new figure is made) and return the axes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from fconcepts import cases
from fconcepts.errors import InputError, require
from fconcepts.worlds import gridworld, taxi
from fconcepts.worlds.gridworld import HEADINGS, GridMap, load_map, target_view

__all__ = [
    "default_state", "draw_gridworld", "draw_gridworld_view", "draw_target_view", "draw_taxi",
    "draw_taxi_view", "draw_view", "figure_rgb", "save_gridworld_png", "save_taxi_png",
    "save_world_png", "world_figure", "world_rgb",
]

_OBSTACLE = "#4a4a4a"
_GOAL = "#3cb371"
_AGENT = "#d62728"
_STAND_COLOURS = ("#e41a1c", "#4daf4a", "#e6c619", "#377eb8")  # R, G, Y, B
_ROTATION = {0: 0.0, 1: -90.0, 2: 180.0, 3: 90.0}  # heading -> degrees, counter-clockwise


def _axes(ax: Axes | None, size: tuple[float, float] = (4.0, 4.0)) -> Axes:
    """``ax``, or the axes of a new Agg figure of ``size`` inches."""
    if ax is not None:
        return ax
    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def _grid_axes(ax: Axes, n_rows: int, n_cols: int) -> None:
    """Cells of unit size, row 0 at the top, thin cell lines, row/column ticks."""
    ax.set_xlim(0, n_cols)
    ax.set_ylim(n_rows, 0)
    ax.set_aspect("equal")
    ax.set_xticks(np.arange(n_cols) + 0.5, [str(c) for c in range(n_cols)], fontsize=7)
    ax.set_yticks(np.arange(n_rows) + 0.5, [str(r) for r in range(n_rows)], fontsize=7)
    ax.tick_params(length=0)
    for k in range(n_cols + 1):
        ax.axvline(k, color="#b4b4b4", lw=0.6, zorder=3)
    for k in range(n_rows + 1):
        ax.axhline(k, color="#b4b4b4", lw=0.6, zorder=3)


def _arrow(ax: Axes, x: float, y: float, heading: int, colour: str = _AGENT,
           size: float = 0.36) -> None:
    """A triangle at cell centre ``(x, y)`` pointing along ``heading`` (0 N, 1 E, 2 S, 3 W)."""
    tri = np.array([[0.0, -1.0], [0.75, 0.8], [-0.75, 0.8]]) * size  # points north (up)
    theta = np.deg2rad(-_ROTATION[heading])  # y axis points down on screen
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    ax.add_patch(Polygon(tri @ rot.T + [x, y], closed=True, color=colour, zorder=5))


def draw_gridworld(grid: GridMap | None = None, state: int | None = None,
                   ax: Axes | None = None, title: str | None = None) -> Axes:
    """Draw the grid world like the paper's Fig. 3: obstacles, the goal, the agent.

    Parameters
    ----------
    grid : GridMap, optional
        The map; the default map by default.
    state : int, optional
        A world state; the agent is drawn as an arrow along its heading.
    ax : matplotlib Axes, optional
        Where to draw; a new figure by default.
    title : str, optional
        The axes title.

    Returns
    -------
    matplotlib Axes
    """
    grid = load_map() if grid is None else grid
    ax = _axes(ax)
    H, W = grid.shape
    _grid_axes(ax, H, W)
    for r, c in np.argwhere(grid.obstacle):
        ax.add_patch(Rectangle((c, r), 1, 1, color=_OBSTACLE, zorder=2))
    gr, gc = grid.goal
    ax.add_patch(Rectangle((gc, gr), 1, 1, color=_GOAL, zorder=2))
    ax.text(gc + 0.5, gr + 0.5, "G", ha="center", va="center", color="white",
            fontsize=11, fontweight="bold", zorder=3)
    if state is not None:
        x, y, h = grid.decode(state)
        _arrow(ax, x + 0.5, y + 0.5, h)
    ax.set_title(title if title is not None else f"grid world ({grid.name} map)", fontsize=9)
    return ax


def draw_taxi(state: int | None = None, ax: Axes | None = None,
              title: str | None = None) -> Axes:
    """Draw the taxi world like the paper's Fig. 7: walls, stands, taxi, passenger.

    Parameters
    ----------
    state : int, optional
        A world state: the taxi (a yellow square, outlined when the passenger rides), the
        waiting passenger (a black dot) and the destination (a thick outline of its stand).
    ax : matplotlib Axes, optional
        Where to draw; a new figure by default.
    title : str, optional
        The axes title.

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax)
    _grid_axes(ax, taxi.N_ROWS, taxi.N_COLS)
    for k, ((r, c), name) in enumerate(zip(taxi.STANDS, taxi.STAND_NAMES, strict=True)):
        ax.add_patch(Rectangle((c, r), 1, 1, color=_STAND_COLOURS[k], alpha=0.35, zorder=2))
        ax.text(c + 0.14, r + 0.2, name, ha="center", va="center", fontsize=9,
                fontweight="bold", color=_STAND_COLOURS[k], zorder=4)
    for r in range(taxi.N_ROWS):  # interior walls: '|' between cells of the map text
        for c in range(taxi.N_COLS - 1):
            if taxi.MAP[1 + r][2 * c + 2] == "|":
                ax.plot([c + 1, c + 1], [r, r + 1], color="black", lw=4, zorder=4)
    ax.add_patch(Rectangle((0, 0), taxi.N_COLS, taxi.N_ROWS, fill=False, lw=4, zorder=4))
    if state is not None:
        row, col, pas, dest = taxi.decode(state)
        dr, dc = taxi.STANDS[dest]
        ax.add_patch(Rectangle((dc + 0.04, dr + 0.04), 0.92, 0.92, fill=False, lw=2.5,
                               ls="--", color=_STAND_COLOURS[dest], zorder=5))
        riding = pas == taxi.IN_TAXI
        ax.add_patch(Rectangle((col + 0.25, row + 0.3), 0.5, 0.4, facecolor="#ffcc00",
                               edgecolor="black" if riding else "#ffcc00",
                               lw=2.5 if riding else 0, zorder=6))
        if not riding:
            pr, pc = taxi.STANDS[pas]
            ax.add_patch(Circle((pc + 0.78, pr + 0.78), 0.12, color="black", zorder=7))
        ax.set_xlabel("yellow: taxi (outlined: passenger riding)\nblack dot: waiting passenger"
                      "\ndashed: destination", fontsize=8, loc="left")
    ax.set_title(title if title is not None else "taxi world", fontsize=9)
    return ax


def draw_view(view: np.ndarray, ax: Axes | None = None, heading: int | None = None,
              centre_label: str = "", title: str | None = None) -> Axes:
    """Draw a 5x5 (or any odd-sized) binary view centred on the agent, north up.

    Parameters
    ----------
    view : ndarray of shape (k, k)
        1 = obstacle or outside the grid (drawn dark), 0 = free; the centre entry is drawn as
        the agent whatever its value.
    ax : matplotlib Axes, optional
        Where to draw; a new figure by default.
    heading : int, optional
        The agent's heading (0..3) for an arrow in the centre.
    centre_label : str
        Text in the centre when no heading is given.
    title : str, optional
        The axes title.

    Returns
    -------
    matplotlib Axes
    """
    view = np.asarray(view)
    require(view.ndim == 2 and view.shape[0] == view.shape[1] and view.shape[0] % 2 == 1,
            f"view must be a square matrix of odd size, got shape {view.shape}")
    ax = _axes(ax)
    k = view.shape[0]
    _grid_axes(ax, k, k)
    ax.set_xticks(np.arange(k) + 0.5, [str(j - k // 2) for j in range(k)], fontsize=7)
    ax.set_yticks(np.arange(k) + 0.5, [str(i - k // 2) for i in range(k)], fontsize=7)
    for i, j in np.argwhere(view != 0):
        if (i, j) != (k // 2, k // 2):
            ax.add_patch(Rectangle((j, i), 1, 1, color=_OBSTACLE, zorder=2))
    c = k // 2
    ax.add_patch(Rectangle((c, c), 1, 1, color="#dbe9f6", zorder=2))
    if heading is not None:
        _arrow(ax, c + 0.5, c + 0.5, int(heading))
    elif centre_label:
        ax.text(c + 0.5, c + 0.5, centre_label, ha="center", va="center", fontsize=10, zorder=3)
    ax.set_title(title if title is not None else "target's view", fontsize=9)
    return ax


def draw_gridworld_view(grid: GridMap | None, state: int, ax: Axes | None = None) -> Axes:
    """Draw the grid-world target's 5x5 view of ``state`` with its heading (``grid``: the
    default map when None)."""
    view = target_view(load_map(grid), state)
    h = int(view[2, 2])
    return draw_view(view, ax, heading=h, title=f"target's view (heading {HEADINGS[h]})")


def draw_taxi_view(state: int, ax: Axes | None = None) -> Axes:
    """Draw the taxi target's sensors of ``state``: the 5x5 matrix, the other fields beneath."""
    reading = taxi.target_reading(state)
    f = taxi.TARGET_FIELDS
    ax = draw_view(reading[slice(*f["view"])].reshape(5, 5), ax, centre_label="T",
                   title="target's sensors")
    blocked = [taxi.ACTION_NAMES[a] for a in range(4) if reading[f["blocked"][0] + a]]
    lines = [f"blocked: {', '.join(blocked) or 'none'}",
             f"riding: {'yes' if reading[f['riding'][0]] else 'no'}",
             f"to passenger: {tuple(int(v) for v in reading[slice(*f['to_passenger'])])}",
             f"to destination: {tuple(int(v) for v in reading[slice(*f['to_destination'])])}"]
    ax.set_xlabel("\n".join(lines), fontsize=8, loc="left")
    return ax


# -- any case, through its record -------------------------------------------------------------

def _drawing(name: str | cases.Case) -> tuple[cases.Case, cases.Drawing]:
    """The case and its drawing; a clear error for an unknown case or one without a picture."""
    try:
        case = cases.get(name)
    except InputError as exc:
        raise InputError(f"world must be a case study: {exc}") from None
    require(case.draw is not None, f"world {case.name!r} has no picture: its case record has "
                                   "no draw (fconcepts.cases.Drawing)")
    return case, case.draw


def _options(grid: GridMap | None, options: dict[str, Any]) -> dict[str, Any]:
    # ``grid``, the grid world's map, predates the case options: it is the ``map`` option
    return options if grid is None else {**options, "map": grid}


def default_state(name: str | cases.Case, grid: GridMap | None = None, **options: Any) -> int:
    """The state a case's picture shows when none is chosen (its drawing's
    ``default_state``; else the first state of the start distribution).

    Parameters
    ----------
    name : str or Case
        The case (a name, ``module:name`` or the record).
    grid : GridMap, optional
        The grid world's map (its ``map`` option).
    **options
        The case's world options.

    Returns
    -------
    int
    """
    case = cases.get(name)
    options = _options(grid, options)
    if case.draw is not None and case.draw.default_state is not None:
        return int(case.draw.default_state(**case.build_kwargs(options)))
    world = case.make(**options)[0]
    return int(np.flatnonzero(world.start > 0)[0])


def draw_target_view(name: str | cases.Case, state: int, grid: GridMap | None = None,
                     ax: Axes | None = None, **options: Any) -> Axes:
    """Draw the target perception's reading of ``state`` in case ``name``.

    Parameters
    ----------
    name : str or Case
        The case.
    state : int
        The world state.
    grid : GridMap, optional
        The grid world's map (its ``map`` option).
    ax : matplotlib Axes, optional
        Where to draw; a new figure by default.
    **options
        The case's world options.

    Returns
    -------
    matplotlib Axes
    """
    case, drawing = _drawing(name)
    require(drawing.view is not None, f"world {case.name!r} draws no target view")
    return drawing.view(int(state), ax, **case.build_kwargs(_options(grid, options)))


def world_figure(name: str | cases.Case, state: int | None = None, grid: GridMap | None = None,
                 view: bool = True, **options: Any) -> Figure:
    """A figure of case ``name``'s world with the agent in ``state`` and, optionally, the
    target's view beside it.

    Parameters
    ----------
    name : str or Case
        The case (a name, ``module:name`` or the record).
    state : int, optional
        The world state shown; :func:`default_state` by default.
    grid : GridMap, optional
        The grid world's map (its ``map`` option).
    view : bool
        Add a second panel with the target's view of ``state`` (if the case draws one).
    **options
        The case's world options.

    Returns
    -------
    matplotlib Figure
    """
    case, drawing = _drawing(name)
    options = _options(grid, options)
    kwargs = case.build_kwargs(options)
    state = default_state(case, **options) if state is None else int(state)
    panels = 2 if view and drawing.view is not None else 1
    fig = Figure(figsize=(8.0 if panels == 2 else 4.4, drawing.height), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, panels, squeeze=False)[0]
    drawing.world(state, axes[0], **kwargs)
    if panels == 2:
        drawing.view(state, axes[1], **kwargs)
    fig.tight_layout()
    return fig


def figure_rgb(fig: Figure) -> np.ndarray:
    """The rendered pixels of an Agg figure, shape (height, width, 3), uint8."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def world_rgb(name: str | cases.Case, state: int, grid: GridMap | None = None,
              **options: Any) -> np.ndarray:
    """The world picture of ``state`` without the view panel, shape (h, w, 3), uint8."""
    return figure_rgb(world_figure(name, state, grid, view=False, **options))


def save_world_png(path: str | Path, name: str | cases.Case, state: int | None = None,
                   grid: GridMap | None = None, view: bool = True, **options: Any) -> Path:
    """Save :func:`world_figure` as a PNG file and return its path."""
    path = Path(path)
    require(path.parent.exists(), f"PNG output folder {str(path.parent)!r} does not exist")
    world_figure(name, state, grid, view, **options).savefig(path, format="png")
    return path


def save_gridworld_png(grid: GridMap | None, path: str | Path, state: int | None = None,
                       view: bool = True) -> Path:
    """Save a PNG of the grid world (paper Fig. 3) with ``grid``'s map; see
    :func:`save_world_png`."""
    return save_world_png(path, gridworld.CASE, state, grid, view)


def save_taxi_png(path: str | Path, state: int | None = None, view: bool = True) -> Path:
    """Save a PNG of the taxi world (paper Fig. 7); see :func:`save_world_png`."""
    return save_world_png(path, taxi.CASE, state, None, view)
