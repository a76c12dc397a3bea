"""The aliasing target sensors of issue 14 (part 4): the paper's literal taxi sensor and a 3x3
grid-world view, beside the defaults, which do not alias (SPEC 1, 8)."""

import numpy as np
import pytest

from fconcepts.cli import main
from fconcepts.errors import InputError
from fconcepts.worlds import gridworld, taxi
from fconcepts.worlds.gridmap import load_map


def test_the_paper_taxi_sensor_is_the_matrix_the_walls_and_the_passenger_status():
    s = taxi.encode(0, 0, 1, 2)  # top-left corner, passenger at G, destination Y
    r = taxi.paper_reading(s)
    assert r.shape == (30,)
    np.testing.assert_array_equal(r, taxi.target_reading(s)[:30])
    view = r[:25].reshape(5, 5)
    assert view[:2].all() and view[:, :2].all() and not view[2:, 2:].any()  # outside: N, W
    assert r[25:29].tolist() == [0, 1, 0, 1]  # north and west blocked by the border
    assert r[29] == 0  # the passenger waits


def test_the_paper_taxi_sensor_aliases_every_passenger_and_destination():
    """It reads the taxi's cell (25) and whether the passenger rides (2): 50 ids for 500
    states; the passenger's and destination's whereabouts are lost."""
    _, p = taxi.taxi_case(sensor="paper")
    t = p["target"]
    assert t.n_ids == 50
    assert t.percept[taxi.encode(2, 3, 0, 1)] == t.percept[taxi.encode(2, 3, 3, 2)]
    assert t.percept[taxi.encode(2, 3, 0, 1)] != t.percept[taxi.encode(2, 3, 4, 1)]  # riding
    assert len(t.aliasing().groups) == 50
    _, default = taxi.taxi_case()
    assert default["target"].n_ids == 500 and not default["target"].aliasing().groups


def test_the_3x3_grid_view_by_hand_and_its_aliasing():
    grid = load_map(None)
    x, y, h = grid.decode(0)
    v = gridworld.target_view(grid, 0, radius=1)
    assert v.shape == (3, 3) and v[1, 1] == h
    padded = np.pad(grid.obstacle, 1, constant_values=True).astype(np.int64)
    expected = padded[y:y + 3, x:x + 3].copy()
    expected[1, 1] = h
    np.testing.assert_array_equal(v, expected)
    _, p = gridworld.gridworld_case(sensor="3x3")
    assert p["target"].n_ids < grid.n_states and p["target"].aliasing().groups
    _, default = gridworld.gridworld_case()
    assert not default["target"].aliasing().groups


def test_unknown_sensors_are_refused_with_the_choices():
    with pytest.raises(InputError, match="choose one of 5x5, 3x3"):
        gridworld.target_perception(load_map(None), "7x7")
    with pytest.raises(InputError, match="choose one of agent-centred, paper"):
        taxi.target_perception("radar")


@pytest.mark.parametrize("case,sensor", [("gridworld", "3x3"), ("taxi", "paper")])
def test_every_mapping_free_condition_runs_with_an_aliasing_sensor(tmp_path, case, sensor):
    from fconcepts.conditions import CONDITIONS

    free = [c for c, cond in CONDITIONS.items() if not cond.uses_mapping]
    assert main(["compare", case, "--option", f"sensor={sensor}", "--runs", "2", "--episodes",
                 "6", "--source-episodes", "300", "--no-figures", "--resamples", "50",
                 "--conditions", ",".join(free), "--out", str(tmp_path)]) == 0
    assert (tmp_path / case / "compare.md").exists()
