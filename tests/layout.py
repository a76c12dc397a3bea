"""Measure a rendered figure's layout: the text a reader must be able to read.

:func:`problems` draws the figure and lists, in words, every visible text (titles, axis labels,
tick labels, legends, annotations) that reaches beyond the canvas, and every two of them that
overlap (tick labels of one axis among themselves, titles against anything, any text against
any other). An empty list is a layout a paper can print.
"""

from __future__ import annotations

from itertools import combinations

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text

TOLERANCE = 0.5  # pixels: extents are shrunk by this much before they are compared


def _visible(t: Text | None) -> bool:
    return t is not None and t.get_visible() and bool(t.get_text().strip())


def _tick_labels(axis) -> list[Text]:
    # the ticks the axis draws (inside its view), not the spare ones it keeps beyond it
    ticks = axis._update_ticks()
    return [t for tick in ticks for t in (tick.label1, tick.label2) if _visible(t)]


def texts(fig: Figure) -> list[tuple[str, Text]]:
    """Every visible text of ``fig`` with a name saying where it is."""
    out = [(f"figure {kind}", getattr(fig, f"_{kind}", None))
           for kind in ("suptitle", "supxlabel", "supylabel")]
    out += [("figure text", t) for t in fig.texts]
    for legend in fig.legends:
        out += [("figure legend", t) for t in (legend.get_title(), *legend.get_texts())]
    for i, ax in enumerate(fig.axes):
        name = f"axes {i}"
        out += [(f"{name} title", t) for t in (ax.title, ax._left_title, ax._right_title)]
        out += [(f"{name} text", t) for t in ax.texts]
        legend = ax.get_legend()
        if legend is not None:
            out += [(f"{name} legend", t) for t in (legend.get_title(), *legend.get_texts())]
        if not ax.axison:
            continue
        for axis_name, axis in ax._axis_map.items():
            out += [(f"{name} {axis_name} label", axis.label),
                    (f"{name} {axis_name} offset", axis.offsetText)]
            out += [(f"{name} {axis_name} tick", t) for t in _tick_labels(axis)]
    seen, unique = set(), []
    for n, t in out:  # fig.texts holds the suptitle and the supxlabel too
        if _visible(t) and id(t) not in seen:
            seen.add(id(t))
            unique.append((n, t))
    return unique


def _overlap(a, b) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > 2 * TOLERANCE
            and min(a.y1, b.y1) - max(a.y0, b.y0) > 2 * TOLERANCE)


def problems(fig: Figure) -> list[str]:
    """What is wrong with ``fig``'s layout (empty: nothing), measured by its renderer."""
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    width, height = fig.canvas.get_width_height()
    found = []
    boxes = [(n, t, t.get_window_extent(renderer)) for n, t in texts(fig)]
    for name, t, box in boxes:
        if (box.x0 < -TOLERANCE or box.y0 < -TOLERANCE or box.x1 > width + TOLERANCE
                or box.y1 > height + TOLERANCE):
            found.append(f"{name} {t.get_text()!r} reaches beyond the canvas "
                         f"({box.x0:.0f}..{box.x1:.0f} x {box.y0:.0f}..{box.y1:.0f} in "
                         f"{width} x {height})")
    for (n1, t1, b1), (n2, t2, b2) in combinations(boxes, 2):
        if _overlap(b1, b2):
            found.append(f"{n1} {t1.get_text()!r} overlaps {n2} {t2.get_text()!r}")
    return found
