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
    else:
        vals, lim = np.asarray(values)[sensor.ids], {}
    ax.pcolormesh(bp, bv, vals.T, cmap=cmap, shading="flat", edgecolors="0.85", lw=0.2, **lim)
    if position is not None:
        ax.plot([position], [velocity], "x", color="black", ms=9, mew=2)
        ax.set_title(f"{sensor.name}: id {int(sensor.read(position, velocity))}", fontsize=9)
    else:
        ax.set_title(sensor.name, fontsize=9)
    ax.set_xlabel("position")
    ax.set_ylabel("velocity")
    return ax
