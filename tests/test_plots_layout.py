"""The figures a paper can print (issue 13): every figure kind rendered and measured by its
renderer (:mod:`layout`): no text beyond the canvas, no two texts overlapping; the measure
itself flags a deliberately bad figure. Also the grouping and styles of the conditions, the
paired difference and its smoothing, the raw view's clipping, the runs said once, the PDF
beside every PNG, and a tiny real ``compare`` run whose every figure is measured."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

from fconcepts import conditions, figures, plots
from fconcepts import plots_concepts as pc
from fconcepts.cli import main
from fconcepts.errors import InputError
from fconcepts.functional import points_from_qtable
from fconcepts.hierarchy import Hierarchy
from fconcepts.metrics import mean_band, window_mean
from layout import problems

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MANY = ("none", "hierarchy", "flat", "top-init", "scaled-advice", "reward-signature",
        "localisation", "localisation-short", "model-matching", "oracle-q", "pi-reuse",
        "oracle-query", "shuffled", "my-own-condition")


def synthetic_curves(names=MANY, runs=5, episodes=60, seed=0) -> dict[str, np.ndarray]:
    """Returns climbing from about -3000 to about 100, each condition shifted a little."""
    rng = np.random.default_rng(seed)
    ep = np.arange(episodes)
    base = 100 - 3100 * np.exp(-ep / 8.0)
    return {n: base + 40 * k * np.exp(-ep / 15.0) + rng.normal(0, 60, (runs, episodes))
            for k, n in enumerate(names)}


def synthetic_hierarchy(n_actions: int, n_states: int = 120, seed: int = 1):
    """A hierarchy over random Q rows that each prefer one action (as the taxi's do)."""
    rng = np.random.default_rng(seed)
    Q = rng.normal(-1.0, 0.3, (n_states, n_actions))
    Q[np.arange(n_states), rng.integers(0, n_actions, n_states)] += 2.0
    points = points_from_qtable(Q, np.full(Q.shape, 0.1), np.ones(Q.shape, np.int64))
    return Hierarchy.build(points, (0.02, 0.1, 0.3, 0.6, 0.9)), Q


# -- the measure can fail ------------------------------------------------------------------

def test_the_measure_flags_clipped_titles_crowded_ticks_and_overlapping_titles():
    fig = Figure(figsize=(3.5, 2.5))
    top, bottom = fig.subplots(2, 1)  # no layout engine: the top axes' ticks meet the title
    top.set_title("a title far too long for a single column figure, so it runs off the canvas")
    top.set_xticks(np.arange(40), [f"label {i}" for i in range(40)])  # crowded
    bottom.set_title("the lower title " * 2)
    found = problems(fig)
    assert any("reaches beyond the canvas" in p and "far too long" in p for p in found)
    assert any("x tick 'label 1'" in p and "overlaps" in p and "x tick 'label 2'" in p
               for p in found)
    assert any("title 'the lower title" in p and "overlaps" in p for p in found)


def test_the_measure_passes_a_plain_figure():
    with plots.style():
        ax = plots.new_figure(plots.COLUMN, 2.4).subplots()
        ax.plot([1, 2, 3], [3, 1, 2])
        ax.set_title("fine")
        ax.set_xlabel("episode")
    assert problems(ax.figure) == []


# -- every figure kind lays out --------------------------------------------------------------

def _curve_kinds():
    few = synthetic_curves(("none", "hierarchy"))
    many = synthetic_curves()
    return {
        "difference, many": lambda: plots.curves_figure(many, "difference", title="case: all"),
        "difference, first 50": lambda: plots.curves_figure(many, "difference", first=50,
                                                            title="case: first 50"),
        "raw, many": lambda: plots.curves_figure(many, "raw", title="case: all conditions"),
        "raw, first 50": lambda: plots.curves_figure(many, "raw", first=50, title="case"),
        "difference, one": lambda: plots.curves_figure(few, "difference",
                                                       title="grid world: curves (Fig. 6)"),
        "raw, one": lambda: plots.curves_figure(few, "raw", title="grid world: learning curves"),
        "raw, none alone": lambda: plots.curves_figure({"none": few["none"]}, "raw"),
        "plot_curves": lambda: plots.plot_curves(few, title="raw").figure,
        "plot_difference": lambda: plots.plot_difference(few, title="difference").figure,
    }


def _concept_kinds():
    out = {}
    for m, names in ((2, None), (3, ("forward", "turn left", "turn right")),
                     (6, ("south", "north", "east", "west", "pickup", "dropoff"))):
        h, Q = synthetic_hierarchy(m)
        out |= {
            f"concept map, {m} actions": lambda h=h, Q=Q, n=names: pc.concept_map_figure(
                h, Q, n, title="case: functional points and their concepts"),
            f"concept map pca, {m} actions": lambda h=h, Q=Q, n=names: pc.concept_map_figure(
                h, Q, n, projection="pca", title="case: functional points"),
            f"concept levels, {m} actions": lambda h=h, Q=Q, n=names: pc.concept_levels_figure(
                h, Q, action_names=n, title="case: concepts of a few levels"),
            f"plot_concept_map, {m} actions": lambda h=h, Q=Q: pc.plot_concept_map(h, Q).figure,
            f"plot_representatives, {m} actions":
                lambda h=h, n=names: pc.plot_representatives(h, action_names=n).figure,
        }
        if m == 3:
            out["sphere"] = lambda h=h, Q=Q, n=names: pc.plot_sphere(
                h, Q, action_names=n, title="case: the unit sphere").figure
    return out


KINDS = _curve_kinds() | _concept_kinds()


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_figure_kind_lays_out(kind):
    fig = KINDS[kind]()
    assert problems(fig) == []
    assert fig.get_figwidth() in (plots.COLUMN, plots.DOUBLE)


def test_fonts_are_column_sized_and_global_rcparams_untouched():
    import matplotlib as mpl

    before = dict(mpl.rcParams)
    fig = KINDS["difference, many"]()
    fig.canvas.draw()
    from layout import texts

    sizes = {t.get_fontsize() for _, t in texts(fig)}
    assert sizes <= {7.0, 8.0, 9.0} and 8.0 in sizes and 9.0 in sizes
    assert dict(mpl.rcParams) == before


# -- grouping and styles ---------------------------------------------------------------------

def test_panels_group_then_cut_into_balanced_chunks_of_at_most_six():
    got = plots.panels(MANY)
    titles = [t for t, _ in got]
    assert titles == ["mapping-free (solid), 1 of 2", "mapping-free (solid), 2 of 2",
                      "known-mapping references (dashed)", "controls (grey)"]
    free = [n for _, names in got[:2] for n in names]
    assert free == ["hierarchy", "flat", "top-init", "scaled-advice", "reward-signature",
                    "localisation", "localisation-short", "model-matching", "my-own-condition"]
    assert [len(names) for _, names in got[:2]] == [4, 5]  # balanced, not 6 + 3
    assert got[2][1] == ("oracle-q", "pi-reuse", "oracle-query") and got[3][1] == ("shuffled",)
    assert all(len(names) <= plots.PANEL for _, names in got)
    assert "none" not in {n for _, names in got for n in names}
    assert plots.panels(["none"]) == []
    # another baseline: none is a panel of its own, first
    assert plots.panels(["none", "hierarchy"], baseline="hierarchy")[0][1] == ("none",)


def test_unknown_conditions_are_mapping_free_and_controls_need_not_exist():
    assert plots.condition_group("my-own-condition") == "mapping-free"
    for name in conditions.CONTROLS:  # optimistic, count-bonus: classified, maybe not defined
        assert plots.condition_group(name) == "control"
    assert plots.panels(["none", "optimistic", "count-bonus"])[0][0] == "controls (grey)"


def test_styles_none_black_known_mapping_dashed_controls_grey_colours_distinct():
    names = ["none", "hierarchy", "flat", "oracle-q", "pi-reuse", "shuffled", "optimistic",
             "count-bonus", "my-own-condition"]
    st = plots.condition_styles(names)
    assert st["none"]["color"] == "black"
    assert st["oracle-q"]["linestyle"] == st["pi-reuse"]["linestyle"] == "--"
    assert st["hierarchy"]["linestyle"] == st["my-own-condition"]["linestyle"] == "-"
    controls = [st[n] for n in ("shuffled", "optimistic", "count-bonus")]
    assert all(c["color"] in plots.GREYS for c in controls)
    assert len({(c["color"], c["marker"]) for c in controls}) == 3
    coloured = [st[n]["color"] for n in ("hierarchy", "flat", "oracle-q", "pi-reuse",
                                         "my-own-condition")]
    assert len(set(coloured)) == 5 and set(coloured) <= set(plots.OKABE_ITO)
    # within any panel, every condition has its own colour
    for _, panel in plots.panels(MANY):
        colours = [plots.condition_styles(panel)[n]["color"] for n in panel]
        assert len(set(colours)) == len(panel)


# -- what the curves show --------------------------------------------------------------------

def test_smooth_is_a_trailing_moving_mean():
    x = np.arange(12, dtype=float).reshape(2, 6) ** 2
    got = plots.smooth(x, 3)
    for e in range(6):
        np.testing.assert_allclose(got[:, e], x[:, max(0, e - 2):e + 1].mean(axis=1))
    np.testing.assert_array_equal(plots.smooth(x, 1), x)
    with pytest.raises(InputError, match="window"):
        plots.smooth(x, 0)


def test_the_window_is_the_one_of_the_times_to_threshold():
    from fconcepts.metrics import JUMPSTART_EPISODES, SMOOTHING
    from fconcepts.statistics import first_reach

    assert plots.WINDOW == SMOOTHING == JUMPSTART_EPISODES
    x = synthetic_curves(("none",), runs=6, episodes=40)["none"]
    level = -500.0
    hit = plots.smooth(x) >= level
    times, observed = first_reach(x, level, plots.WINDOW)
    assert observed.all()
    np.testing.assert_array_equal(times, hit.argmax(axis=1) + 1)


def test_the_difference_figure_draws_the_paired_smoothed_difference_and_its_band():
    curves = synthetic_curves(("none", "hierarchy", "oracle-q"), runs=7, episodes=30)
    ax = plots.plot_difference(curves, window=10)
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    d = plots.smooth(curves["hierarchy"] - curves["none"], 10)
    mean, lo, hi = mean_band(d)
    np.testing.assert_allclose(lines["hierarchy"].get_ydata(), mean)
    # the value at episode 10 is the jumpstart: the paired difference of episodes 1-10
    jump = window_mean(curves["hierarchy"], "jumpstart") - window_mean(curves["none"],
                                                                         "jumpstart")
    assert mean[9] == pytest.approx(jump.mean())
    band = [c for c in ax.collections if c.get_label() != "none (zero)"][0]
    ys = band.get_paths()[0].vertices[:, 1]
    assert ys.min() == pytest.approx(lo.min()) and ys.max() == pytest.approx(hi.max())
    assert list(lines["none (zero)"].get_ydata()) == [0.0, 0.0]
    with pytest.raises(InputError, match="paired"):
        plots.paired_differences({"none": np.zeros((3, 5)), "hierarchy": np.zeros((2, 5))})
    with pytest.raises(InputError, match="baseline"):
        plots.curves_figure({"hierarchy": np.zeros((3, 5))}, "difference")


def test_the_raw_view_is_clipped_and_says_where_the_first_50_is_whole():
    curves = synthetic_curves(("none", "hierarchy"), episodes=200)
    full = plots.curves_figure(curves, "raw", title="t")
    low = full.axes[0].get_ylim()[0]
    assert -3000 < low < -100
    assert "view clipped at" in full._suptitle.get_text()
    first = plots.curves_figure(curves, "raw", first=50, title="t")
    assert first.axes[0].get_ylim()[0] < -2900 and "clipped" not in first._suptitle.get_text()
    assert first.axes[0].get_xlim() == (1, 50)


def test_the_runs_are_said_once_in_the_caption_never_in_a_legend():
    fig = plots.curves_figure(synthetic_curves(runs=4), "difference", title="t")
    assert fig._suptitle.get_text().count("4 runs") == 1
    assert "trailing mean of 10 episodes" in fig._suptitle.get_text().replace("\n", " ")
    legends = [t.get_text() for ax in fig.axes if ax.get_legend()
               for t in ax.get_legend().get_texts()]
    assert legends and not any("run" in t for t in legends)


# -- files -------------------------------------------------------------------------------------

def test_save_writes_a_png_and_a_reproducible_pdf_beside_it(tmp_path):
    path = plots.save(plots.plot_curves(synthetic_curves(("none", "flat"))),
                      tmp_path / "x.png")
    assert path == tmp_path / "x.png" and path.read_bytes()[:8] == PNG_MAGIC
    pdf = (tmp_path / "x.pdf").read_bytes()
    assert pdf[:5] == b"%PDF-"
    plots.save(plots.plot_curves(synthetic_curves(("none", "flat"))), tmp_path / "y.png")
    assert (tmp_path / "y.pdf").read_bytes() == pdf


def test_curve_figures_names_and_no_difference_without_none(tmp_path):
    got = figures.curve_figures(synthetic_curves(("none", "hierarchy")), tmp_path, "curves",
                                "t")
    assert [p.name for p in got] == ["curves_difference.png", "curves_difference_first50.png",
                                     "curves.png", "curves_first50.png"]
    got = figures.curve_figures(synthetic_curves(("hierarchy", "flat")), tmp_path / "..",
                                "other", "t")
    assert [p.name for p in got] == ["other.png", "other_first50.png"]
    assert all(p.with_suffix(".pdf").exists() for p in got)


def test_concept_figures_for_six_actions_and_none_for_foreign_rows(tmp_path):
    h, Q = synthetic_hierarchy(6)
    result = SimpleNamespace(source=SimpleNamespace(hierarchy=h, Q=Q))
    got = figures._concept_figures(result, tmp_path, None, "taxi")
    assert [p.name for p in got] == ["functional_points.png", "concept_levels.png"]
    h3, Q3 = synthetic_hierarchy(3)
    got = figures._concept_figures(SimpleNamespace(source=SimpleNamespace(hierarchy=h3, Q=Q3)),
                                   tmp_path, None)
    assert got[-1].name == "functional_points_3d.png"
    small = SimpleNamespace(source=SimpleNamespace(hierarchy=h, Q=Q[:10]))
    assert figures._concept_figures(small, tmp_path / "none") == []


def test_the_coarse_level_and_its_colours():
    h, _ = synthetic_hierarchy(6)
    lv = pc.coarse_level(h)
    sizes = [len(level.concepts) for level in h.levels]
    assert sizes[lv - 1] <= pc.MAX_CONCEPTS and all(s > pc.MAX_CONCEPTS for s in sizes[:lv - 1])
    coarse = pc._Coarse(h, 1, pc.MAX_CONCEPTS)  # too many: the 7 largest, the rest "other"
    assert len(coarse.colour) == pc.MAX_CONCEPTS - 1 and coarse.others
    assert len(set(coarse.colour.values())) == len(coarse.colour)


def test_star_coordinates_put_a_one_hot_point_on_its_corner():
    q = np.eye(6)
    proj = pc.Projection(q)
    np.testing.assert_allclose(proj(q), proj.corners, atol=1e-12)
    np.testing.assert_allclose(proj(q + 0.3), proj(q), atol=1e-12)  # a common shift: nothing


# -- a tiny real run ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_compare(tmp_path_factory):
    """``compare gridworld`` on 3 runs x 20 episodes, every saved figure kept for measuring."""
    out = tmp_path_factory.mktemp("figs")
    saved, original = {}, plots.save

    def recording(fig_or_ax, path, dpi=None):
        fig = fig_or_ax if isinstance(fig_or_ax, Figure) else fig_or_ax.get_figure()
        saved[Path(path).name] = fig
        return original(fig_or_ax, path, dpi)

    mp = pytest.MonkeyPatch()
    mp.setattr(plots, "save", recording)
    try:
        assert main(["compare", "gridworld", "--runs", "3", "--episodes", "20",
                     "--source-episodes", "300", "--jobs", "1", "--resamples", "50",
                     "--conditions", "none,hierarchy,oracle-q,shuffled",
                     "--out", str(out)]) == 0
    finally:
        mp.undo()
    return out / "gridworld", saved


def test_a_real_run_writes_every_figure_with_its_pdf(tiny_compare):
    folder, saved = tiny_compare
    expected = {"curves_difference.png", "curves_difference_first50.png", "curves.png",
                "curves_first50.png", "map.png", "functional_points.png", "concept_levels.png",
                "functional_points_3d.png", "curves_all_difference.png",
                "curves_all_difference_first50.png", "curves_all.png", "curves_all_first50.png"}
    assert expected <= set(saved)
    for png in folder.glob("*.png"):
        assert png.read_bytes()[:8] == PNG_MAGIC
        assert png.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-", png.name
    report = (folder / "report.md").read_text()
    assert report.index("![curves_difference](curves_difference.png)") < \
        report.index("![curves](curves.png)")
    assert "![curves_all_difference](curves_all_difference.png)" in \
        (folder / "compare.md").read_text()


@pytest.mark.parametrize("name", sorted({
    "curves_difference.png", "curves_difference_first50.png", "curves.png",
    "curves_first50.png", "functional_points.png", "concept_levels.png",
    "functional_points_3d.png", "curves_all_difference.png", "curves_all.png", "map.png"}))
def test_a_real_run_figure_lays_out(tiny_compare, name):
    fig = tiny_compare[1][name]
    assert problems(fig) == []
    if name != "map.png":  # the world's picture has the size fconcepts.worlds.render gives it
        assert fig.get_figwidth() in (plots.COLUMN, plots.DOUBLE)
