"""The figures of a result folder, each a PNG with a vector PDF beside it (:func:`plots.save
<fconcepts.plots.save>`); the reports link the PNGs.

``reproduce`` (:func:`make_figures`, for ``report.md``):

- ``curves_difference.png``, ``curves_difference_first50.png``: the main learning-curve figure,
  each condition's paired difference to ``none`` (run k minus run k), a trailing moving mean
  of :data:`fconcepts.plots.WINDOW` episodes, with its 95 % band over runs; only when ``none``
  ran beside another condition;
- ``curves.png``, ``curves_first50.png``: the raw curves beside it, ``none`` in black in every
  panel (the all-episode view clipped so that the first episodes do not squash the rest; the
  caption says where);
- ``map.png``: the case's picture (a case that draws);
- ``functional_points.png`` (the functional points coloured by their coarse concept, and what
  each coarse representative holds), ``concept_levels.png`` (the centres of a few levels) and,
  for three actions, ``functional_points_3d.png`` (the unit sphere, paper Fig. 4): for a case
  whose record asks for concept figures (``Case.concept_figures``).

``compare`` (:func:`compare_figures`, for ``compare.md``): the four curve figures of all
conditions, named ``curves_all*`` (``curves_all_difference.png``, ...), since ``compare``'s folder
holds the reproduction's ``curves*`` too.

Conditions are grouped in panels of at most six (:func:`fconcepts.plots.panels`).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from fconcepts import cases, plots
from fconcepts import plots_concepts as pc
from fconcepts.errors import InputError

log = logging.getLogger(__name__)

FIRST = 50  # episodes of the "_first50" figures


def curve_figures(curves: dict[str, np.ndarray], folder: Path, stem: str, title: str,
                  window: int | None = None, baseline: str = "none") -> list[Path]:
    """The learning-curve figures of ``curves`` into ``folder``: ``<stem>_difference.png`` and
    ``<stem>_difference_first50.png`` (when ``baseline`` ran beside another condition), then
    ``<stem>.png`` and ``<stem>_first50.png``; returns the PNG paths, the main figure first.

    Parameters
    ----------
    curves : dict of str to ndarray of shape (n_runs, n_episodes)
        Per-run returns of each condition (paired runs).
    folder : Path
        Where the files go.
    stem : str
        The files' common stem.
    title : str
        The figures' title; the caption that follows it says what is drawn.
    window : int, optional
        Episodes of the difference's moving mean (default :data:`fconcepts.plots.WINDOW`).
    baseline : str
        The condition the differences are taken to.
    """
    window = plots.WINDOW if window is None else window
    folder = Path(folder)
    out = []
    if baseline in curves and len(curves) > 1:
        for first, suffix in ((None, ""), (FIRST, f"_first{FIRST}")):
            fig = plots.curves_figure(curves, "difference", baseline=baseline, first=first,
                                      window=window, title=_title(title, first))
            out.append(plots.save(fig, folder / f"{stem}_difference{suffix}.png"))
    for first, suffix in ((None, ""), (FIRST, f"_first{FIRST}")):
        fig = plots.curves_figure(curves, "raw", baseline=baseline, first=first,
                                  title=_title(title, first))
        out.append(plots.save(fig, folder / f"{stem}{suffix}.png"))
    return out


def _title(title: str, first: int | None) -> str:
    return title if first is None else f"{title}, first {first} episodes"


def make_figures(result, world, perceptions) -> list[Path]:
    """The case's figures (module docstring) into ``result.folder``; returns the PNG paths,
    in the order ``report.md`` shows them."""
    cfg, folder = result.config, result.folder
    case = cases.get(cfg.case)
    curves = {c: result.data[c]["returns"] for c in result.data}
    paper = f" (paper {case.paper_figure})" if case.paper_figure else ""
    out = curve_figures(curves, folder, "curves", f"{case.name}: learning curves{paper}")
    out += _world_figures(case, case.build_kwargs(cfg.options), folder)
    if case.concept_figures and world.n_actions >= 2:
        out += _concept_figures(result, folder, case.action_names, case.name)
    return out


def compare_figures(result) -> list[Path]:
    """``compare``'s figures of all conditions (``curves_all*``) into ``result.folder``;
    returns the PNG paths, the main figure first."""
    curves = {c: result.data[c]["returns"] for c in result.data}
    return curve_figures(curves, result.folder, "curves_all",
                         f"{result.config.spec.name}: all conditions")


def _world_figures(case: cases.Case, options: dict, folder: Path) -> list[Path]:
    """``map.png``: the case's picture (none for a case that does not draw)."""
    if case.draw is None:
        return []
    from fconcepts.worlds import render

    return [plots.save(render.world_figure(case, **options), Path(folder) / "map.png")]


def _concept_figures(result, folder: Path, action_names=None, name: str = "") -> list[Path]:
    """``functional_points.png``, ``concept_levels.png`` and, for three actions,
    ``functional_points_3d.png`` (none when the hierarchy's states are no rows of the source's
    Q table, e.g. a hierarchy read from a file of points)."""
    h, Q = result.source.hierarchy, np.asarray(result.source.Q)
    try:
        pc.functional_points(h, Q)
    except InputError as exc:
        log.warning("no concept figures: %s", exc)
        return []
    folder = Path(folder)
    names = tuple(action_names) if action_names else tuple(f"a{j}" for j in range(Q.shape[1]))
    prefix = f"{name}: " if name else ""
    out = [plots.save(pc.concept_map_figure(h, Q, names, title=f"{prefix}functional points "
                                                               "and their concepts"),
                      folder / "functional_points.png"),
           plots.save(pc.concept_levels_figure(h, Q, action_names=names,
                                               title=f"{prefix}concepts of a few levels"),
                      folder / "concept_levels.png")]
    if Q.shape[1] == 3:
        ax = pc.plot_sphere(h, Q, action_names=names, title=f"{prefix}the unit sphere")
        out.append(plots.save(ax, folder / "functional_points_3d.png"))
    return out
