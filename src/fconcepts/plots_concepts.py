"""Pictures of the source's functional space and its concepts (paper Fig. 4, 5), for any number
of actions.

A functional point ``q(s) = Q(s) / |Q(s)|`` is drawn in 2-D by :class:`Projection`:

- ``"actions"`` (the default; star coordinates): the actions are the corners ``c_a`` of a
  regular polygon (a triangle for three actions, a hexagon for the taxi's six) and a point
  sits at ``sum_a q(s, a) c_a``. The corners sum to zero, so adding the same value to every
  action moves nothing: the picture shows how the actions compare. A state whose one action
  stands out sits at its corner, one with two good actions between their corners, one with
  all actions alike in the middle; for three actions it is the view of the unit sphere along
  its (1, 1, 1) diagonal. The concepts, which group states by what they prefer, fall apart
  even where the principal components stack them (the taxi's near one-hot points);
- ``"pca"``: the first two principal components of the points (their share of the variance on
  the axes).

Points are coloured by their concept at a *coarse* level (:func:`coarse_level`: the lowest with
at most :data:`MAX_CONCEPTS` concepts), one colour each from Okabe and Ito's colour-blind-safe
palette, so that 261 level-1 concepts are not drawn in a repeating palette; the coarse concepts'
centres (their representatives) are stars, the level-1 centres on request small crosses.
:func:`plot_representatives` says what each representative holds: its centre's value per
action. For three actions the unit sphere itself is drawn too (:func:`plot_sphere`).

Every function takes ``ax=None`` and returns the axes, or builds and returns a figure; none
shows. The style is :mod:`fconcepts.plots`'.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fconcepts import plots
from fconcepts.errors import require
from fconcepts.hierarchy import Hierarchy

MAX_CONCEPTS = 8  # the coarse level: the lowest with at most this many concepts
#: The coarse concepts' colours: Okabe and Ito's eight (colour-blind safe), yellow and black
#: last; pale grey for the concepts beyond them ("other").
CONCEPT_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#56B4E9", "#CC79A7", "#F0E442",
                   "#000000")
OTHER = "#BBBBBB"
PROJECTIONS = ("actions", "pca")


def coarse_level(h: Hierarchy, max_concepts: int = MAX_CONCEPTS) -> int:
    """The lowest level (1-based) with at most ``max_concepts`` concepts; the top level when
    none has so few."""
    for lv in h.levels:
        if len(lv.concepts) <= max_concepts:
            return lv.level
    return h.levels[-1].level


def labels(h: Hierarchy, level: int, n_rows: int) -> np.ndarray:
    """The concept id of each input row (state) at ``level`` (1-based), -1 where uncovered;
    shape (n_rows,)."""
    out = np.full(n_rows, -1, dtype=np.int64)
    for c in h.level(level).concepts:
        out[np.asarray(c.states, dtype=np.int64)] = c.id
    return out


def functional_points(h: Hierarchy, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``Q`` the hierarchy covers (and ``|Q| > 0``) and their points
    ``q = Q / |Q|``, shapes (n,) and (n, n_actions)."""
    Q = np.asarray(Q, dtype=float)
    states = np.concatenate([np.asarray(c.states, dtype=np.int64) for c in h.levels[0].concepts])
    require(Q.ndim == 2 and Q.shape[1] >= 2 and states.size > 0 and states.max() < Q.shape[0],
            f"the hierarchy's states (up to {states.max(initial=-1)}) must be rows of a Q table "
            f"of at least two actions, got shape {Q.shape}")
    L = np.linalg.norm(Q, axis=1)
    rows = np.unique(states[L[states] > 0])
    return rows, Q[rows] / L[rows, None]


class Projection:
    """A 2-D picture of functional points (module docstring): ``kind`` ``"actions"`` or
    ``"pca"`` (fitted on ``q``, shape (n, m)); call it on points of shape (k, m)."""

    def __init__(self, q: np.ndarray, kind: str = "actions",
                 action_names: Sequence[str] | None = None) -> None:
        require(kind in PROJECTIONS, f"projection must be one of {PROJECTIONS}, got {kind!r}")
        q = np.asarray(q, dtype=float)
        self.kind, m = kind, q.shape[1]
        self.n_points = q.shape[0]
        self.names = list(action_names) if action_names is not None else \
            [f"a{j}" for j in range(m)]
        angle = 2 * np.pi * np.arange(m) / m
        # the first corner on top; two actions: the plane of q itself (q lies on the circle)
        self.corners = np.eye(2) if m == 2 else np.column_stack([np.sin(angle), np.cos(angle)])
        self.mean = q.mean(axis=0)
        _, s, vt = np.linalg.svd(q - self.mean, full_matrices=False)
        vt = np.vstack([vt, np.zeros((2, m))])[:2]
        # each axis signed so that its largest loading is positive (no arbitrary mirror)
        self.axes = vt * np.where(vt[np.arange(2), np.abs(vt).argmax(axis=1)] < 0, -1.0,
                                  1.0)[:, None]
        self.variance = np.concatenate([s**2, np.zeros(2)])[:2] / max(float((s**2).sum()),
                                                                      1e-300)
        self.radius = max(1.0, float(np.linalg.norm(self(q), axis=1).max()))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        return (x - self.mean) @ self.axes.T if self.kind == "pca" else x @ self.corners

    def decorate(self, ax, xy: np.ndarray, names: bool = True) -> None:
        """Axis labels (PCA), or the action polygon with its corners named and a view that
        holds it and the points drawn, ``xy`` (actions)."""
        if self.kind == "pca":
            ax.set_xlabel(f"principal component 1 ({self.variance[0]:.0%} of variance)")
            ax.set_ylabel(f"principal component 2 ({self.variance[1]:.0%})")
            ax.grid(alpha=0.3)
            return
        ring = np.vstack([self.corners, self.corners[:1]])
        ax.plot(ring[:, 0], ring[:, 1], color="0.75", lw=0.6, zorder=0)
        r = self.radius
        for (x, y), name in zip(self.corners, self.names, strict=True):
            ax.plot([0, r * x], [0, r * y], color="0.85", lw=0.5, zorder=0)
            if names:
                ax.text(1.06 * r * x, 1.06 * r * y, name, ha="center" if abs(x) < 0.3 else
                        ("left" if x > 0 else "right"), va="center" if abs(y) < 0.9 else
                        ("bottom" if y > 0 else "top"), fontsize=8, color="0.3")
        ends = np.vstack([1.06 * r * self.corners, xy])
        (x0, y0), (x1, y1) = ends.min(axis=0), ends.max(axis=0)
        pad = 0.08 * r
        ax.set_xlim(x0 - 5 * pad, x1 + 5 * pad)  # room for the names left and right
        ax.set_ylim(y0 - 2 * pad, y1 + 2 * pad)
        ax.set_aspect("equal")
        ax.set_axis_off()


class _Coarse:
    """The coarse concepts of a figure: the level, the concepts coloured and the others."""

    def __init__(self, h: Hierarchy, level: int | None, max_concepts: int) -> None:
        self.level = coarse_level(h, max_concepts) if level is None else level
        concepts = h.level(self.level).concepts
        ranked = sorted(concepts, key=lambda c: (-len(c.states), c.id))
        n_col = min(max_concepts, len(CONCEPT_COLOURS))  # the largest ones when too many
        shown = ranked[:n_col if len(ranked) <= n_col else n_col - 1]
        self.concepts = sorted(shown, key=lambda c: c.id)
        self.colour = {c.id: CONCEPT_COLOURS[i] for i, c in enumerate(self.concepts)}
        self.others = [c for c in concepts if c.id not in self.colour]

    def colours(self, ids) -> list[str]:
        return [self.colour.get(int(i), OTHER) for i in ids]

    @staticmethod
    def label(c) -> str:
        n = len(c.states)
        return f"concept {c.id} ({n} state{'s' if n != 1 else ''})"


def plot_concept_map(h: Hierarchy, Q: np.ndarray, ax=None, level: int | None = None,
                     max_concepts: int = MAX_CONCEPTS, projection: str = "actions",
                     action_names: Sequence[str] | None = None,
                     legend: str | None = "right", fine_centres: bool = False):
    """The functional points in 2-D (:class:`Projection`), coloured by their concept at the
    coarse ``level`` (default :func:`coarse_level`); the level's centres (its
    representatives) as stars with a black edge; with ``fine_centres`` the level-1 centres as
    small black crosses.

    Parameters
    ----------
    h : Hierarchy
        The source's hierarchy (rows of ``Q`` are the states its concepts cover).
    Q : ndarray of shape (n_states, n_actions)
        The source's Q table.
    ax : matplotlib Axes, optional
        Where to draw (default: a new double-column figure, the legend right of the map).
    level : int, optional
        The level the colours show.
    max_concepts : int
        The coarse level's largest size (:func:`coarse_level`).
    projection : {"actions", "pca"}
        The 2-D picture (:class:`Projection`).
    action_names : sequence of str, optional
        The actions' names (default ``a0, a1, ...``).
    legend : {"right", "inside", None}
        Where the legend goes.
    fine_centres : bool
        Mark the level-1 centres too.
    """
    rows, q = functional_points(h, Q)
    proj = Projection(q, projection, action_names)
    coarse = _Coarse(h, level, max_concepts)
    lab = labels(h, coarse.level, np.asarray(Q).shape[0])[rows]
    ax = plots._axes(ax, plots.DOUBLE, 3.2)
    with plots.style():
        xy = proj(q)
        for c in coarse.concepts:
            m = lab == c.id
            ax.scatter(xy[m, 0], xy[m, 1], s=10, color=coarse.colour[c.id], lw=0,
                       label=coarse.label(c))
        if coarse.others:
            m = ~np.isin(lab, list(coarse.colour))
            ax.scatter(xy[m, 0], xy[m, 1], s=10, color=OTHER, lw=0,
                       label=f"{len(coarse.others)} other concepts "
                             f"({sum(len(c.states) for c in coarse.others)} states)")
        if fine_centres:
            c1 = proj(h.levels[0].center_q)
            ax.scatter(c1[:, 0], c1[:, 1], s=9, marker="+", color="black", lw=0.5,
                       label=f"level-1 centres ({len(c1)})")
        cl = proj(np.array([c.center_q for c in coarse.concepts]))
        ax.scatter(cl[:, 0], cl[:, 1], s=60, marker="*", lw=0.7, edgecolors="black",
                   color=coarse.colours([c.id for c in coarse.concepts]))
        ax.scatter([], [], s=60, marker="*", lw=0.7, edgecolors="black", color="white",
                   label=f"level-{coarse.level} centres (representatives)")
        proj.decorate(ax, np.vstack([xy, cl]))
        ax.set_title(f"level {coarse.level} (eps {h.level(coarse.level).eps:g}): "
                     f"{len(h.level(coarse.level).concepts)} concepts", loc="left")
        plots._legend(ax, legend)
    return ax


def plot_representatives(h: Hierarchy, ax=None, level: int | None = None,
                         max_concepts: int = MAX_CONCEPTS,
                         action_names: Sequence[str] | None = None):
    """What the coarse concepts' representatives hold: their centre ``q`` per action as a
    grey heatmap (darker: higher), one row a concept (its label on its colour of
    :func:`plot_concept_map`), each cell written out, the best of each row's
    ``action_values`` (what the target is advised towards) in bold.

    Parameters
    ----------
    h : Hierarchy
        The source's hierarchy.
    ax : matplotlib Axes, optional
        Where to draw (default: a new single-column figure).
    level : int, optional
        The level shown (default :func:`coarse_level`).
    max_concepts : int
        The coarse level's largest size.
    action_names : sequence of str, optional
        The actions' names (default ``a0, a1, ...``).
    """
    coarse = _Coarse(h, level, max_concepts)
    cq = np.array([c.center_q for c in coarse.concepts])
    m = cq.shape[1]
    names = list(action_names) if action_names is not None else [f"a{j}" for j in range(m)]
    ax = plots._axes(ax, plots.COLUMN, 2.6)
    with plots.style():
        ax.imshow(cq, cmap="Greys", vmin=-1, vmax=1, aspect="auto")
        for i, c in enumerate(coarse.concepts):
            best = int(np.argmax(c.action_values))
            for j in range(m):
                ax.text(j, i, f"{cq[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if cq[i, j] > 0.4 else "black",
                        fontweight="bold" if j == best else "normal")
        ax.set_xticks(range(m), names, rotation=30 if m > 3 else 0,
                      ha="right" if m > 3 else "center")
        ax.set_yticks(range(len(coarse.concepts)), [f"concept {c.id}" for c in coarse.concepts])
        for tick, c in zip(ax.get_yticklabels(), coarse.concepts, strict=True):
            tick.set_bbox({"facecolor": coarse.colour[c.id], "alpha": 0.45, "lw": 0,
                           "pad": 1.0})
        ax.tick_params(length=0)
        ax.set_title(f"level-{coarse.level} centres: q", loc="left")
    return ax


def concept_map_figure(h: Hierarchy, Q: np.ndarray, action_names: Sequence[str] | None = None,
                       max_concepts: int = MAX_CONCEPTS, projection: str = "actions",
                       title: str = ""):
    """``functional_points``: :func:`plot_concept_map` beside :func:`plot_representatives`,
    double column, with a caption saying what is drawn."""
    where = ("at the sum of the action corners weighted by its values" if projection ==
             "actions" else "on their first two principal components")
    with plots.style():
        fig = plots.new_figure(plots.DOUBLE, 4.4)
        left, right = fig.subplots(1, 2, width_ratios=(1.0, 1.0))
        plot_concept_map(h, Q, ax=left, max_concepts=max_concepts, projection=projection,
                         action_names=action_names, legend=None)
        fig.legend(*left.get_legend_handles_labels(), loc="outside lower left", ncols=3,
                   columnspacing=1.0, handletextpad=0.3)
        plot_representatives(h, ax=right, max_concepts=max_concepts, action_names=action_names)
        fig.suptitle(plots._caption(
            title, f"Dots: the source's states, their functional points q(s) = Q(s)/|Q(s)| "
            f"({where}), coloured by their concept at the coarse level (the lowest with at "
            f"most {max_concepts} concepts); stars: those concepts' centres. Right: each "
            "centre's q per action; bold: the best of its action values.", plots.DOUBLE))
    return fig


def concept_levels_figure(h: Hierarchy, Q: np.ndarray, levels: Sequence[int] | None = None,
                          max_concepts: int = MAX_CONCEPTS, projection: str = "actions",
                          action_names: Sequence[str] | None = None, title: str = ""):
    """``concept_levels``: the centres of a few levels (default: 1, one between, and the coarse
    level) in the projection of the points, each centre's area its number of states and its
    colour its coarse concept's, so that one sees which fine concepts merge into which coarse
    one; the points themselves in pale grey."""
    rows, q = functional_points(h, Q)
    proj = Projection(q, projection, action_names)
    coarse = _Coarse(h, None, max_concepts)
    lab = labels(h, coarse.level, np.asarray(Q).shape[0])
    levels = sorted({1, (1 + coarse.level) // 2, coarse.level}) if levels is None else levels
    xy = proj(q)
    biggest = max(len(c.states) for c in h.level(coarse.level).concepts)  # one scale for all
    with plots.style():
        fig = plots.new_figure(plots.DOUBLE, 2.9)
        axs = fig.subplots(1, len(levels), sharex=True, sharey=True, squeeze=False)[0]
        for ax, lv in zip(axs, levels, strict=True):
            ax.tick_params(labelsize=plots.STYLE["xtick.labelsize"])
            ax.scatter(xy[:, 0], xy[:, 1], s=3, color="0.85", lw=0)
            cs = h.level(lv).concepts
            cxy = proj(np.array([c.center_q for c in cs]))
            n = np.array([len(c.states) for c in cs], dtype=float)
            ax.scatter(cxy[:, 0], cxy[:, 1], s=3 + 90 * n / biggest, edgecolors="black",
                       color=coarse.colours([lab[c.states[0]] for c in cs]), lw=0.3)
            proj.decorate(ax, np.vstack([xy, cxy]))
            ax.set_title(f"level {lv} (eps {h.level(lv).eps:g}): {len(cs)} concepts",
                         loc="left")
        handles = [axs[0].scatter([], [], s=20, color=coarse.colour[c.id],
                                  label=f"concept {c.id}") for c in coarse.concepts]
        fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 4),
                   title=f"colour: the concept at level {coarse.level}", columnspacing=1.0,
                   handletextpad=0.2)
        fig.suptitle(plots._caption(
            title, "Each circle: the centre of one concept of the level, its area the states "
            "it covers, its colour the coarse concept it lies in; grey: the functional "
            "points.", plots.DOUBLE))
    return fig


def plot_sphere(h: Hierarchy, Q: np.ndarray, ax=None, max_concepts: int = MAX_CONCEPTS,
                action_names: Sequence[str] = ("a0", "a1", "a2"), title: str = ""):
    """The functional points of a 3-action agent on the unit sphere (paper Fig. 4), coloured
    by their coarse concept, its centres as stars. ``ax``: a 3-d axes (default: a new
    single-column figure)."""
    rows, q = functional_points(h, Q)
    require(q.shape[1] == 3, f"the sphere needs three actions, got {q.shape[1]}")
    coarse = _Coarse(h, None, max_concepts)
    lab = labels(h, coarse.level, np.asarray(Q).shape[0])[rows]
    with plots.style():
        if ax is None:
            ax = plots.new_figure(plots.COLUMN, 3.4).add_subplot(projection="3d")
        u, v = np.mgrid[0:2 * np.pi:40j, 0:np.pi:20j]
        ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v),
                          color="0.88", lw=0.3)
        ax.scatter(q[:, 0], q[:, 1], q[:, 2], c=coarse.colours(lab), s=5, depthshade=False,
                   lw=0)
        cq = np.array([c.center_q for c in coarse.concepts])
        ax.scatter(cq[:, 0], cq[:, 1], cq[:, 2], c=coarse.colours([c.id for c in
                                                                   coarse.concepts]),
                   marker="*", s=70, edgecolors="black", lw=0.6, depthshade=False)
        for axis, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), action_names, strict=True):
            axis.set_ticks([-1, 0, 1])
            axis.set_label_text(f"q({name})")
            axis.labelpad = -6
        ax.tick_params(labelsize=7, pad=-2)
        ax.set_box_aspect(None, zoom=0.85)
        ax.set_title("\n".join([*([title] if title else []), f"colour: level-{coarse.level} "
                                "concept; stars: centres"]), loc="left")
    return ax
