"""Pictures of the worlds and of the target's view."""

import numpy as np
import pytest
from matplotlib.axes import Axes

from fconcepts.errors import InputError
from fconcepts.worlds import gridworld as gw
from fconcepts.worlds import render
from fconcepts.worlds import taxi as tx

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
OBSTACLE = (0x4A, 0x4A, 0x4A)


def _count(rgb, colour):
    return int(np.all(rgb == np.array(colour, dtype=np.uint8), axis=-1).sum())


@pytest.mark.parametrize(("name", "state"), [("gridworld", None), ("gridworld", 17),
                                             ("taxi", None), ("taxi", tx.encode(0, 1, 4, 2))])
def test_png_files(tmp_path, name, state):
    path = render.save_world_png(tmp_path / f"{name}.png", name, state)
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000


def test_convenience_savers(tmp_path):
    grid = gw.load_map()
    assert render.save_gridworld_png(grid, tmp_path / "g.png").read_bytes()[:8] == PNG_MAGIC
    assert render.save_taxi_png(tmp_path / "t.png", view=False).read_bytes()[:8] == PNG_MAGIC


def test_gridworld_picture_shows_obstacles_goal_and_agent():
    grid = gw.load_map()
    rgb = render.world_rgb("gridworld", grid.encode(0, 9, 0), grid)
    assert rgb.dtype == np.uint8 and rgb.shape[2] == 3
    dark = _count(rgb, OBSTACLE)
    # 22 obstacle cells of about 36 x 36 pixels each, drawn under thin grid lines
    assert 22 * 30 * 30 < dark < 22 * 40 * 40
    assert _count(rgb, (0x3C, 0xB3, 0x71)) > 30 * 30  # the goal cell
    assert _count(rgb, (0xD6, 0x27, 0x28)) > 100  # the agent's arrow


def test_target_view_picture():
    grid = gw.load_map()
    s = grid.encode(0, 9, 0)
    ax = render.draw_target_view("gridworld", s, grid)
    assert isinstance(ax, Axes) and ax.get_title() == "target's view (heading north)"
    rgb = render.figure_rgb(ax.figure)
    view = gw.target_view(grid, s)
    n_dark = int(view.sum()) - int(view[2, 2])  # the centre is the agent, not an obstacle
    assert n_dark == 18
    cell = (rgb.shape[0] * rgb.shape[1]) / 25 * 0.4  # generous lower bound on a cell's pixels
    assert _count(rgb, OBSTACLE) > n_dark * cell
    ax = render.draw_target_view("taxi", tx.encode(0, 1, 4, 2))
    assert "riding: yes" in ax.get_xlabel() and "to destination: (4, -1)" in ax.get_xlabel()


def test_draw_functions_reuse_axes():
    ax = render.draw_taxi(tx.encode(2, 2, 0, 3))
    assert render.draw_gridworld(state=0, ax=ax) is ax
    assert render.draw_view(np.zeros((3, 3), int), centre_label="x").get_title() == \
        "target's view"


def test_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="odd size"):
        render.draw_view(np.zeros((4, 4)))
    with pytest.raises(InputError, match="does not exist"):
        render.save_world_png(tmp_path / "missing" / "x.png", "taxi")
    with pytest.raises(InputError, match="world must be"):
        render.world_figure("maze")


def test_default_states():
    grid = gw.load_map()
    assert grid.decode(render.default_state("gridworld", grid)) == (0, 9, 0)
    assert tx.decode(render.default_state("taxi")) == (2, 2, 0, 3)
