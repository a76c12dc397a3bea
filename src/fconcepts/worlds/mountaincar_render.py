"""Pictures of the Mountain Car case: the car on its hill, and a sensor's cells over the
(position, velocity) plane with the car's cell marked (matplotlib imported when drawing)."""

from __future__ import annotations

from typing import Any

import numpy as np

from fconcepts.worlds.mountaincar_sensors import (
    MAX_POSITION,
    MAX_SPEED,
    MIN_POSITION,
    AxisSensor,
    height,
)


def _axes(ax: Any) -> Any:
    if ax is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(4.4, 4.0), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    return ax


def draw_hill(position: float, velocity: float, ax: Any = None) -> Any:
    """The hill, the goal flag at 0.5 and the car at ``position`` (an arrow: its velocity)."""
    ax = _axes(ax)
    x = np.linspace(MIN_POSITION, MAX_POSITION, 300)
    ax.plot(x, height(x), color="0.3")
    ax.axvline(0.5, color="tab:green", lw=1, ls="--")
    ax.plot([0.5], [height(0.5)], marker=">", color="tab:green", ms=10)
    h = float(height(position))
    ax.plot([position], [h], "o", color="tab:red", ms=9)
    ax.annotate("", xy=(position + 8 * velocity, h), xytext=(position, h),
                arrowprops={"arrowstyle": "->", "color": "tab:red"})
    ax.set_xlim(MIN_POSITION, MAX_POSITION)
    ax.set_xlabel("position")
    ax.set_ylabel("height")
    ax.set_title(f"x = {position:.3f}, v = {velocity:.4f}", fontsize=9)
    return ax


def draw_sensor(sensor: AxisSensor, position: float | None = None,
                velocity: float | None = None, ax: Any = None,
                values: np.ndarray | None = None, cmap: str = "tab20") -> Any:
    """A sensor's bins over the (position, velocity) plane, coloured by ``values`` (one per
    id; default: the id), with the car's state marked."""
    ax = _axes(ax)
    bp = np.concatenate([[MIN_POSITION], sensor.pos_edges, [MAX_POSITION]])
    bv = np.concatenate([[-MAX_SPEED], sensor.vel_edges, [MAX_SPEED]])
    if values is None:  # the ids, in the colour map's 20 colours (neighbours differ)
        vals, lim = sensor.ids % 20, {"vmin": 0, "vmax": 19}
    else:  # categorical values below 20 keep the colour map's colours
        vals = np.asarray(values, dtype=float)[sensor.ids]
        lim = {"vmin": 0, "vmax": 19} if np.nanmax(vals) < 20 else {}
    ax.pcolormesh(bp, bv, vals.T, cmap=cmap, shading="flat", edgecolors="0.85", lw=0.2, **lim)
    if position is not None:
        ax.plot([position], [velocity], "x", color="black", ms=9, mew=2)
        ax.set_title(f"{sensor.name}: id {int(sensor.read(position, velocity))}", fontsize=9)
    else:
        ax.set_title(sensor.name, fontsize=9)
    ax.set_xlabel("position")
    ax.set_ylabel("velocity")
    return ax


def chosen_levels(counts: list[int], n: int = 4) -> list[int]:
    """Up to ``n`` levels (1-based) to draw: level 1 and the first levels with at most 40,
    12 and 4 concepts (each once)."""
    out = [1]
    for cap in (40, 12, 4):
        lev = next((i + 1 for i, c in enumerate(counts) if c <= cap), None)
        if lev is not None and lev not in out:
            out.append(lev)
    return out[:n]


def concepts_plane(hierarchy: Any, sensor: AxisSensor, levels: list[int] | None = None) -> Any:
    """The source's concepts over the (position, velocity) plane: each cell of the source's
    sensor coloured by its concept (white: no functional point), one panel per level.

    Parameters
    ----------
    hierarchy : Hierarchy
        The source's hierarchy; a concept's ``states`` are the source's ids.
    sensor : AxisSensor
        The source's sensor (its ids are the hierarchy's states).
    levels : list of int, optional
        The levels drawn (default :func:`chosen_levels`).

    Returns
    -------
    matplotlib Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    counts = [len(lev.concepts) for lev in hierarchy.levels]
    levels = levels or chosen_levels(counts)
    fig = Figure(figsize=(3.6 * len(levels), 3.4), dpi=100)
    FigureCanvasAgg(fig)
    for ax, lev in zip(fig.subplots(1, len(levels), squeeze=False)[0], levels, strict=True):
        vals = np.full(sensor.n_ids, np.nan)
        for c in hierarchy.levels[lev - 1].concepts:
            vals[np.asarray(c.states, dtype=np.int64)] = c.id % 20
        draw_sensor(sensor, ax=ax, values=vals)
        ax.set_title(f"level {lev}: {counts[lev - 1]} concepts", fontsize=9)
    fig.tight_layout()
    return fig
