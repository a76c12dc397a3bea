"""The Mountain Car sensors (issue 15, part 2): their cuts, their reading of float states, and
the figures of how two sensors' ids relate and how far from Markov one is, worked by hand on
small grids."""

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts.errors import InputError
from fconcepts.worlds.mountaincar import mountaincar_world, sensors
from fconcepts.worlds.mountaincar_checks import sensor_model, value_iteration
from fconcepts.worlds.mountaincar_sensors import (
    AxisSensor,
    grid_sensor,
    height,
    markov_spread,
    physical_sensor,
    relation,
)

# cells: position cut at -0.5, 0.0, 0.3 and velocity at 0 (4 x 2 cells, i * 2 + j)
PE, VE = np.array([-0.5, 0.0, 0.3]), np.array([0.0])
A = AxisSensor("a", [0.0], [], [[0], [1]])  # left or right of 0
B = AxisSensor("b", [-0.5, 0.3], [0.0], np.arange(6).reshape(3, 2))
VISITS = np.array([1, 0, 2, 3, 4, 0, 5, 6])


def test_sensors_over_cells_by_hand():
    assert A.over_cells(PE, VE).tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    assert B.over_cells(PE, VE).tolist() == [0, 1, 2, 3, 2, 3, 4, 5]
    with pytest.raises(InputError, match="not among the world's cell edges"):
        A.over_cells(np.array([0.1]), VE)


def test_relation_by_hand():
    a, b = A.over_cells(PE, VE), B.over_cells(PE, VE)
    r = relation(a, b, VISITS)
    # b ids visited 0, 2, 3, 4, 5 (weights 1, 6, 3, 5, 6); only id 2 spans two a ids
    assert r.sources_per_id.tolist() == [1, 2, 1, 1, 1]
    assert r.mean_sources == pytest.approx(27 / 21)
    h2 = -(1 / 3) * np.log2(1 / 3) - (2 / 3) * np.log2(2 / 3)  # a given b = 2: 2/6, 4/6
    assert r.conditional_entropy == pytest.approx(6 / 21 * h2)
    back = relation(b, a, VISITS)  # each a id overlaps three b ids
    assert back.sources_per_id.tolist() == [3, 3] and back.mean_sources == 3.0
    same = relation(b, b, VISITS)
    assert same.mean_sources == 1.0 and same.conditional_entropy == 0.0


def test_markov_spread_by_hand():
    # two cells, one action: cell 0 stays, cell 1 ends the episode
    P = sp.csr_matrix(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    # one id over both, visits 1 and 3: the id's mixture is (1/4 stay, 3/4 end)
    assert markov_spread(np.array([0, 0]), P, np.array([1, 3])) == pytest.approx(
        (1 * 0.75 + 3 * 0.25) / 4)
    assert markov_spread(np.array([0, 1]), P, np.array([1, 3])) == 0.0  # Markov


def test_the_case_sensors():
    s = sensors()
    assert s["source"].n_ids == 400 and s["grid"].n_ids == 18 * 24
    assert s["physical"].n_ids == 8 * 5 * 2
    g = grid_sensor(4, 2, shift=0.5)  # width 0.45 and 0.07: edges shifted by half a cell
    assert np.allclose(g.pos_edges, [-0.975, -0.525, -0.075, 0.375])
    assert np.allclose(g.vel_edges, [-0.035, 0.035])
    p = physical_sensor(2, 1)  # one height level (0.544) cut on both slopes; direction
    assert p.n_ids == 4 and np.allclose(height(p.pos_edges), 0.1 + 0.888 * 0.5, atol=1e-3)
    left, right = p.read(-1.1, -0.01), p.read(0.2, -0.01)  # both up the hills, moving left
    assert left == right != p.read(-0.5, -0.01) and p.read(0.2, 0.01) != right


@settings(max_examples=50, deadline=None)
@given(st.floats(-1.2, 0.6), st.floats(-0.07, 0.07))
def test_a_sensor_reads_a_state_as_its_cell_does(x, v):
    world = mountaincar_world()
    for s in sensors().values():
        assert s.read(x, v) == s.over_cells(world.pos_edges, world.vel_edges)[
            world.cell_of(x, v)]


def test_sensor_model_is_a_distribution_and_value_iteration_solves_it():
    world = mountaincar_world()
    ids = sensors()["physical"].over_cells(world.pos_edges, world.vel_edges)
    P = sensor_model(world, ids, np.ones(world.n_states))
    assert P.shape == (3, 80, 81) and np.allclose(P.sum(axis=2), 1.0)
    # a two-id chain by hand: id 0 -> id 1 -> end, reward -1 a step
    chain = np.zeros((1, 2, 3))
    chain[0, 0, 1] = chain[0, 1, 2] = 1.0
    assert value_iteration(chain, 0.5)[:, 0] == pytest.approx([-1.5, -1.0])
