"""Figures a paper can print: learning curves (paper Fig. 6, 8) as paired differences to
``none`` and as raw curves; the concept pictures (Fig. 4, 5) are in
:mod:`fconcepts.plots_concepts`, the figures of a result folder in :mod:`fconcepts.figures`.

Every figure is sized for a journal column (:data:`COLUMN`, :data:`DOUBLE` wide) with 8-9 pt
fonts (:data:`STYLE`, applied by :func:`style` inside the functions, never to the global
rcParams) and a constrained layout, and :func:`save` writes it as a PNG and a vector PDF beside
it. Conditions are grouped (:func:`panels`: mapping-free, known-mapping, controls, then chunks of
at most six) and drawn in one style per group (:func:`condition_styles`): mapping-free solid,
known-mapping dashed, controls grey with markers, the baseline ``none`` black; colours within a
panel from the Okabe-Ito palette, which colour-blind readers tell apart. The number of runs is
said once, in the figure's caption (its suptitle), never per legend entry. Functions take
``ax=None`` (a new figure) and return the axes, or build and return a figure; none shows.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from fconcepts import conditions
from fconcepts.errors import InputError, require
from fconcepts.io import atomic_save_figure
from fconcepts.metrics import SMOOTHING, mean_band

COLUMN, DOUBLE = 3.5, 7.2  # inches: a journal's single and double column
#: The rcParams of every figure (:func:`style`): 8 pt text, 9 pt titles, TrueType fonts in the
#: PDF (editable text, accepted by journals), thin lines.
STYLE = {"font.size": 8, "axes.titlesize": 9, "axes.labelsize": 8, "xtick.labelsize": 8,
         "ytick.labelsize": 8, "legend.fontsize": 8, "figure.titlesize": 9,
         "figure.labelsize": 8, "axes.linewidth": 0.6, "lines.linewidth": 1.2,
         "xtick.major.width": 0.6, "ytick.major.width": 0.6, "grid.linewidth": 0.4,
         "legend.frameon": False, "legend.handlelength": 2.4, "pdf.fonttype": 42,
         "ps.fonttype": 42, "savefig.dpi": 200}
#: Okabe and Ito's colour-blind-safe qualitative palette, without its black (the baseline's)
#: and with its yellow last (faint on white).
OKABE_ITO = ("#0072B2", "#D55E00", "#009E73", "#E69F00", "#CC79A7", "#56B4E9", "#F0E442")
GREYS = ("0.4", "0.55", "0.7")  # the controls: shades of grey, told apart by their markers
MARKERS = ("o", "s", "^", "D", "v", "P")
BASELINE_COLOUR = "black"
PANEL = 6  # conditions per panel, at most
#: Episodes of the difference figures' trailing moving mean: :data:`fconcepts.metrics.SMOOTHING`,
#: the moving mean of the per-run times to threshold, and the jumpstart window, so that the
#: value at episode 10 is the jumpstart.
WINDOW = SMOOTHING
CLIP = 0.1  # the raw curves' view starts at the lowest value after this share of episodes
_GROUP_TITLES = {"baseline": "no transfer", "mapping-free": "mapping-free (solid)",
                 "known-mapping": "known-mapping references (dashed)", "control": "controls (grey)"}


def style():
    """The context of every figure of this package: ``rc_context(STYLE)``."""
    return mpl.rc_context(STYLE)


def new_figure(width: float, height: float) -> Figure:
    """A figure of ``width`` x ``height`` inches with a constrained layout and an Agg canvas
    (no pyplot: nothing global is touched, nothing is shown)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _axes(ax, width: float = COLUMN, height: float = 2.4):
    if ax is None:
        with style():
            ax = new_figure(width, height).subplots()
    ax.tick_params(labelsize=STYLE["xtick.labelsize"])  # ticks are made lazily, at drawing
    return ax


def condition_group(name: str) -> str:
    """:func:`fconcepts.conditions.group`; a control of :data:`fconcepts.conditions.CONTROLS`
    not (yet) defined is a control, any other name it does not know (a user's own condition)
    mapping-free."""
    try:
        return conditions.group(name)
    except InputError:
        return "control" if name in conditions.CONTROLS else "mapping-free"


def panels(names: Sequence[str], size: int = PANEL,
           baseline: str = "none") -> list[tuple[str, tuple[str, ...]]]:
    """The conditions of ``names`` but ``baseline``, by group (in the order of
    :data:`fconcepts.conditions.GROUPS`), each group cut into balanced chunks of at most
    ``size``: a list of (panel title, names)."""
    require(size >= 1, f"panel size must be >= 1, got {size}")
    out = []
    for grp in conditions.GROUPS:
        names_g = [n for n in names if n != baseline and condition_group(n) == grp]
        k = -(-len(names_g) // size)  # chunks, of sizes differing by at most one
        for i in range(k):
            title = _GROUP_TITLES[grp] + (f", {i + 1} of {k}" if k > 1 else "")
            out.append((title, tuple(names_g[i * len(names_g) // k:
                                             (i + 1) * len(names_g) // k])))
    return out


def condition_styles(names: Sequence[str], baseline: str = "none") -> dict[str, dict]:
    """Line keywords per condition: ``baseline`` black; mapping-free solid and known-mapping
    dashed, each in the next colour of :data:`OKABE_ITO`; controls grey with markers."""
    out, k, g = {}, 0, 0
    for name in names:
        grp = condition_group(name)
        if name == baseline:
            out[name] = {"color": BASELINE_COLOUR, "linestyle": "-"}
        elif grp == "control":
            out[name] = {"color": GREYS[g % len(GREYS)], "linestyle": "-",
                         "marker": MARKERS[g % len(MARKERS)], "markersize": 3}
            g += 1
        else:
            out[name] = {"color": OKABE_ITO[k % len(OKABE_ITO)],
                         "linestyle": "--" if grp == "known-mapping" else "-"}
            k += 1
    return out


def smooth(x: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Trailing moving mean over episodes: the value at episode e is the mean of episodes
    ``e - window + 1 .. e`` (of all episodes so far while ``e < window``), per run.

    Parameters
    ----------
    x : ndarray of shape (n_runs, n_episodes)
        Per-run values.
    window : int
        Episodes per mean; 1 leaves ``x`` as it is.
    """
    x = np.asarray(x, dtype=float)
    require(isinstance(window, int | np.integer) and window >= 1,
            f"smoothing window must be an integer >= 1, got {window!r}")
    c = np.cumsum(x, axis=-1)
    out = c.copy()
    out[..., window:] -= c[..., :-window]
    return out / np.minimum(np.arange(1, x.shape[-1] + 1), window)


def paired_differences(curves: Mapping[str, np.ndarray],
                       baseline: str = "none") -> dict[str, np.ndarray]:
    """Run k of each condition minus run k of ``baseline`` (runs are paired by seed), for
    every condition but the baseline."""
    require(baseline in curves, f"the difference figure needs the baseline {baseline!r}")
    base = np.asarray(curves[baseline], dtype=float)
    out = {}
    for name, x in curves.items():
        if name != baseline:
            require(np.shape(x) == base.shape, f"{name!r} has shape {np.shape(x)}, the "
                    f"baseline {baseline!r} {base.shape}: runs must be paired")
            out[name] = np.asarray(x, dtype=float) - base
    return out


def _runs(curves: Mapping[str, np.ndarray]) -> str:
    n = sorted({np.shape(x)[0] for x in curves.values()})
    return f"{n[0]} runs" if len(n) == 1 else f"{n[0]}-{n[-1]} runs"


def _lines(ax, curves: Mapping[str, np.ndarray], styles: dict, first: int | None) -> None:
    """Run means with their 95 % Student-t bands."""
    for name, x in curves.items():
        mean, lo, hi = mean_band(x)
        n = len(mean) if first is None else min(first, len(mean))
        ep = np.arange(1, n + 1)
        st = dict(styles[name])
        if "marker" in st:
            st["markevery"] = max(1, n // 8)
        ax.plot(ep, mean[:n], label=name, **st)
        ax.fill_between(ep, lo[:n], hi[:n], color=st["color"], alpha=0.18, lw=0)
    ax.set_xlim(1, max(2, n))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # episodes
    ax.grid(alpha=0.3)


def _legend(ax, where: str | None) -> None:
    if where == "right":
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    elif where == "inside":
        ax.legend(loc="best")


def plot_curves(curves: Mapping[str, np.ndarray], ax=None, first: int | None = None,
                title: str = "", reference: str = "none", legend: str | None = "inside"):
    """Run-mean return per episode with its 95 % band (Student-t over runs), unsmoothed, one
    line per condition; ``reference`` (when present) black.

    Parameters
    ----------
    curves : dict of str to ndarray of shape (n_runs, n_episodes)
        Per-run returns of each condition.
    ax : matplotlib Axes, optional
        Where to draw (default: a new single-column figure).
    first : int, optional
        Show only the first ``first`` episodes.
    title : str
        Axes title.
    reference : str
        The condition drawn in black.
    legend : {"inside", "right", None}
        Where the legend goes: inside the axes, right of them, nowhere.
    """
    ax = _axes(ax)
    with style():
        _lines(ax, curves, condition_styles(list(curves), reference), first)
        ax.set_ylabel("return (mean over runs)")
        ax.set_title(title, loc="left")
        _legend(ax, legend)
    return ax


def plot_difference(curves: Mapping[str, np.ndarray], baseline: str = "none", ax=None,
                    window: int = WINDOW, first: int | None = None, title: str = "",
                    legend: str | None = "inside"):
    """Per condition, the paired difference to ``baseline`` (run k minus run k), smoothed per
    run by a trailing moving mean of ``window`` episodes (:func:`smooth`), its mean over runs
    with a 95 % Student-t band over runs; a zero line stands for the baseline.

    Parameters
    ----------
    curves : dict of str to ndarray of shape (n_runs, n_episodes)
        Per-run returns of each condition; must hold ``baseline``.
    baseline : str
        The condition subtracted.
    ax : matplotlib Axes, optional
        Where to draw (default: a new single-column figure).
    window : int
        Episodes of the moving mean (1: no smoothing).
    first : int, optional
        Show only the first ``first`` episodes.
    title : str
        Axes title.
    legend : {"inside", "right", None}
        Where the legend goes.
    """
    diffs = {n: smooth(d, window) for n, d in paired_differences(curves, baseline).items()}
    ax = _axes(ax)
    with style():
        ax.axhline(0.0, color=BASELINE_COLOUR, lw=0.8, label=f"{baseline} (zero)")
        _lines(ax, diffs, condition_styles(list(diffs), baseline), first)
        ax.set_ylabel(f"return minus {baseline}'s")
        ax.set_title(title, loc="left")
        _legend(ax, legend)
    return ax


def _floor(curves: Mapping[str, np.ndarray], clip: float) -> tuple[float, float, int]:
    """The raw view's lower limit (the lowest band after the first ``clip`` share of the
    episodes), the lowest band value of all, and the episodes the limit skips."""
    lows = {n: mean_band(x)[1] for n, x in curves.items()}
    lowest = min(float(lo.min()) for lo in lows.values())
    skip = int(np.ceil(clip * next(iter(lows.values())).size))
    if skip >= next(iter(lows.values())).size:  # too few episodes to clip any
        return lowest, lowest, 0
    return min(float(lo[skip:].min()) for lo in lows.values()), lowest, skip


def curves_figure(curves: Mapping[str, np.ndarray], kind: str = "difference", *,
                  baseline: str = "none", first: int | None = None, window: int = WINDOW,
                  title: str = "", clip: float | None = CLIP, panel_size: int = PANEL) -> Figure:
    """The learning-curve figure: one panel per group chunk (:func:`panels`), a shared
    episode axis, the number of runs and what is drawn said once, in the caption.

    ``kind="difference"`` (the main figure): :func:`plot_difference` per panel, smoothed by
    ``window`` episodes. ``kind="raw"``: :func:`plot_curves` per panel with ``baseline`` in
    black in every panel as the reference; on all episodes (``first=None``) and with ``clip``,
    the view starts at the lowest band value after the first ``clip`` share of the episodes,
    so that the first episodes (far lower: -3000 against -100) do not squash the rest; the
    caption says so and how low they go (the ``first``-episode figure shows them whole).
    Panels share both axes. One panel of at most three conditions: a single column, the legend
    inside; else double width, legends to the right.
    """
    require(kind in ("raw", "difference"), f"kind must be 'raw' or 'difference', got {kind!r}")
    require(kind == "raw" or baseline in curves,
            f"the difference figure needs the baseline {baseline!r} among the conditions")
    groups = panels(list(curves), panel_size, baseline) or [("", ())]
    wide = len(groups) > 1 or len(groups[0][1]) > 3
    with style():
        fig = new_figure(DOUBLE if wide else COLUMN,
                         (1.75 * len(groups) + 0.9) if wide else 2.9)
        axes = fig.subplots(len(groups), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
        where = "right" if wide else "inside"
        for ax, (label, names) in zip(axes, groups, strict=True):
            ax.tick_params(labelsize=STYLE["xtick.labelsize"])
            if kind == "raw":
                sub = {n: curves[n] for n in (baseline, *names) if n in curves}
                plot_curves(sub, ax=ax, first=first, title=label, reference=baseline,
                            legend=where)
            else:
                plot_difference({n: curves[n] for n in (baseline, *names)}, baseline, ax=ax,
                                window=window, first=first, title=label, legend=where)
            ax.set_ylabel("")
        axes[-1].set_xlabel("episode")
        if kind == "raw":
            what = "mean return over runs with 95\u00a0% band (Student-t), unsmoothed"
            fig.supylabel("return")
            if first is None and clip is not None:
                floor, lowest, skip = _floor(curves, clip)
                if lowest < floor:
                    top = max(float(mean_band(x)[2].max()) for x in curves.values())
                    axes[0].set_ylim(floor - 0.05 * (top - floor), top + 0.05 * (top - floor))
                    what += (f"; view clipped at {floor:,.0f} (the lowest after episode "
                             f"{skip}): earlier episodes reach {lowest:,.0f}")
        else:
            what = (f"paired difference to {baseline} (run k minus run k), trailing mean of "
                    f"{window} episodes, mean over runs with 95\u00a0% band (Student-t)")
            fig.supylabel(f"return minus {baseline}'s")
        fig.suptitle(_caption(title, f"{_runs(curves)}; {what}.", fig.get_figwidth()))
    return fig


def _caption(title: str, text: str, width: float) -> str:
    """``title`` and ``text`` wrapped to the figure's width (9 pt: about 15 characters per
    inch)."""
    chars = int(width * 15)
    return "\n".join([*textwrap.wrap(title, chars), *textwrap.wrap(text, chars)])


def save(fig_or_ax, path: str | Path, dpi: int | None = None) -> Path:
    """Save a figure (or an axes' figure) as ``path`` (PNG) and as a vector PDF beside it
    (same stem), each atomically; return the PNG's path. A figure without a layout engine
    gets ``tight_layout`` first; a pyplot figure is closed."""
    fig = fig_or_ax if isinstance(fig_or_ax, Figure) else fig_or_ax.get_figure()
    path = Path(path)
    with style():
        if fig.get_layout_engine() is None:
            fig.tight_layout()
        atomic_save_figure(fig, path, dpi=dpi or STYLE["savefig.dpi"])
        # no creation date: the same figure gives the same PDF bytes
        atomic_save_figure(fig, path.with_suffix(".pdf"), metadata={"CreationDate": None})
    if getattr(fig.canvas, "manager", None) is not None:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path
