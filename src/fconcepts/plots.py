"""Figures: learning curves with confidence bands (paper Fig. 6, 8) and the functional space of
a 3-action agent (Fig. 4, 5). Each function takes ``ax=None``, returns the axes and never shows.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fconcepts.io import atomic_save_figure  # noqa: E402
from fconcepts.metrics import mean_band  # noqa: E402

_COLOURS = {"none": "tab:gray", "hierarchy": "tab:blue"}
# colours for the other conditions, in order: tab10 without the reserved ones, then the light
# halves of tab20 and dark tab20b ones, so that up to 20 conditions get distinct colours
_PALETTE = ("tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink",
            "tab:olive", "tab:cyan", "#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5",
            "#c49c94", "#f7b6d2", "#dbdb8d", "#9edae5", "#393b79", "#637939", "#8c6d31")


def condition_colours(names) -> dict[str, str]:
    """A distinct colour per condition name (``none`` grey and ``hierarchy`` blue always)."""
    out, k = {}, 0
    for name in names:
        if name in _COLOURS:
            out[name] = _COLOURS[name]
        else:
            out[name] = _PALETTE[k % len(_PALETTE)]
            k += 1
    return out


def plot_curves(curves: dict[str, np.ndarray], ax=None, first: int | None = None,
                title: str = ""):
    """Run-mean return per episode with its 95 % band, one line per condition.

    Parameters
    ----------
    curves : dict of str to ndarray of shape (n_runs, n_episodes)
        Per-run returns of each condition.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).
    first : int, optional
        Show only the first ``first`` episodes.
    title : str
        Axes title.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    colours = condition_colours(curves)
    for name, x in curves.items():
        mean, lo, hi = mean_band(x)
        n = len(mean) if first is None else min(first, len(mean))
        ep = np.arange(1, n + 1)
        colour = colours[name]
        ax.plot(ep, mean[:n], color=colour, lw=1.4, label=f"{name} ({x.shape[0]} runs)")
        ax.fill_between(ep, lo[:n], hi[:n], color=colour, alpha=0.25, lw=0)
    ax.set_xlabel("episode")
    ax.set_ylabel("mean return over runs")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    return ax


def _sphere(ax) -> None:
    u, v = np.mgrid[0:2 * np.pi:40j, 0:np.pi:20j]
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v), color="0.85",
                      lw=0.3)


def plot_points_3d(q: np.ndarray, labels: np.ndarray, centers: np.ndarray | None = None,
                   ax=None, title: str = "", axis_names=("forward", "left", "right")):
    """Functional points of a 3-action agent on the unit sphere, coloured by concept (Fig. 4).

    Parameters
    ----------
    q : ndarray of shape (n_points, 3)
        Normalised action values.
    labels : ndarray of shape (n_points,)
        The concept of each point.
    centers : ndarray of shape (n_concepts, 3), optional
        Concept centres, drawn as black crosses.
    ax : matplotlib 3-d Axes, optional
        Where to draw (default: a new figure).
    title : str
        Axes title.
    axis_names : tuple of str
        Names of the three actions.
    """
    if ax is None:
        fig = plt.figure(figsize=(6, 6))
        ax = fig.add_subplot(projection="3d")
    _sphere(ax)
    ax.scatter(q[:, 0], q[:, 1], q[:, 2], c=labels % 20, cmap="tab20", s=14, depthshade=False)
    if centers is not None:
        ax.scatter(centers[:, 0], centers[:, 1], centers[:, 2], c="k", marker="x", s=8,
                   linewidths=0.6, alpha=0.7)
    ax.set_xlabel(f"q({axis_names[0]})")
    ax.set_ylabel(f"q({axis_names[1]})")
    ax.set_zlabel(f"q({axis_names[2]})")
    ax.set_title(title)
    return ax


def save(fig_or_ax, path: Path) -> Path:
    """Save a figure (or an axes' figure) as PNG and close it."""
    fig = fig_or_ax.figure if hasattr(fig_or_ax, "figure") and not hasattr(fig_or_ax, "savefig") \
        else fig_or_ax
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)
