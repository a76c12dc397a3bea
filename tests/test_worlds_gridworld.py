"""The grid world (paper 7.1): map parsing, transitions, start, noise, perceptions."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binom

from fconcepts.errors import InputError
from fconcepts.perception import decision_states
from fconcepts.worlds import gridworld as gw
from fconcepts.worlds import make_case, make_world

DEFAULT_MAP = """\
......#..G
.##...#...
.#....#.#.
.#..#...#.
....##....
.........#
.##...#..#
..#...##..
..#.......
.....#...."""

F, L, R = gw.FORWARD, gw.TURN_LEFT, gw.TURN_RIGHT
N, E, S, W = range(4)


@pytest.fixture(scope="module")
def grid():
    return gw.load_map()


@pytest.fixture(scope="module")
def world(grid):
    return gw.gridworld_world(grid)


def only(world, s, a):
    """The single outcome of a deterministic (s, a)."""
    (out,) = world.outcomes(s, a)
    return out


def test_default_map(grid):
    assert grid.to_text() == DEFAULT_MAP
    assert grid.shape == (10, 10) and grid.goal == (0, 9) and grid.name == "default"
    assert grid.n_cells == 78 and grid.n_states == 312


def test_encoding_roundtrip(grid):
    for s in range(grid.n_states):
        assert grid.encode(*grid.decode(s)) == s
    assert grid.decode(0) == (0, 0, N) and grid.decode(5) == (1, 0, E)
    assert grid.goal_states().tolist() == [4 * 8 + h for h in range(4)]  # 9th cell of row 0
    with pytest.raises(InputError, match="obstacle"):
        grid.encode(6, 0, N)
    with pytest.raises(InputError, match="outside"):
        grid.encode(10, 0, N)
    with pytest.raises(InputError, match="out of range"):
        grid.decode(312)


def test_start_uniform_over_non_goal_states(grid, world):
    goal = grid.goal_states()
    assert np.all(world.start[goal] == 0)
    rest = np.delete(world.start, goal)
    np.testing.assert_allclose(rest, 1 / 308)
    starts = np.flatnonzero(world.start > 0)
    assert starts.size == 308
    assert np.array_equal(decision_states(world), starts)  # every start state is valid
    for s in starts:
        x, y, h = grid.decode(int(s))
        assert not grid.is_obstacle(y, x) and (y, x) != grid.goal


def test_turns(grid, world):
    s = grid.encode(3, 3, N)
    assert only(world, s, L) == (1.0, grid.encode(3, 3, W), -1.0, False)
    assert only(world, s, R) == (1.0, grid.encode(3, 3, E), -1.0, False)
    s = grid.encode(3, 3, W)
    assert only(world, s, L) == (1.0, grid.encode(3, 3, S), -1.0, False)
    assert only(world, s, R) == (1.0, grid.encode(3, 3, N), -1.0, False)


def test_forward_moves_and_bumps(grid, world):
    # free moves in every direction from (x, y) = (3, 2)
    for h, (x2, y2) in zip(range(4), [(3, 1), (4, 2), (3, 3), (2, 2)], strict=True):
        assert only(world, grid.encode(3, 2, h), F) == (1.0, grid.encode(x2, y2, h), -1.0, False)
    # obstacles east of (0, 1), south of (4, 2), east of (3, 4), west of (7, 0): stay, -10
    for x, y, h in [(0, 1, E), (4, 2, S), (3, 4, E), (7, 0, W)]:
        s = grid.encode(x, y, h)
        assert only(world, s, F) == (1.0, s, -10.0, False)
    # borders and corners
    for x, y, h in [(0, 0, N), (0, 0, W), (0, 9, S), (0, 9, W), (9, 9, E), (9, 9, S),
                    (4, 0, N), (9, 7, E)]:
        s = grid.encode(x, y, h)
        assert only(world, s, F) == (1.0, s, -10.0, False)


def test_goal(grid, world):
    goal_north, goal_east = grid.encode(9, 0, N), grid.encode(9, 0, E)
    assert only(world, grid.encode(9, 1, N), F) == (1.0, goal_north, 100.0, True)
    assert only(world, grid.encode(8, 0, E), F) == (1.0, goal_east, 100.0, True)
    for s in grid.goal_states():  # absorbing, never acted in
        for a in range(3):
            assert only(world, int(s), a) == (1.0, int(s), 0.0, True)
    assert not np.isin(grid.goal_states(), decision_states(world)).any()


def test_greedy_policy_reaches_goal_from_every_start(grid, world):
    q = world.value_iteration(0.9)
    assert q[grid.encode(9, 1, N), F] == pytest.approx(100.0)
    assert q[grid.encode(9, 2, N), F] == pytest.approx(-1.0 + 0.9 * 100.0)
    for s0 in np.flatnonzero(world.start > 0):
        s, done, steps = int(s0), False, 0
        while not done:
            _, s, _, done = only(world, s, int(np.argmax(q[s])))
            steps += 1
            assert steps <= 60, f"greedy policy from state {s0} does not reach the goal"


def test_noise_outcomes(grid):
    w = gw.gridworld_world(grid, noise=0.3)
    s = grid.encode(3, 3, N)
    outs = w.outcomes(s, F)
    assert [round(o[0], 12) for o in outs] == [0.7, 0.15, 0.15]
    assert [o[1] for o in outs] == [grid.encode(3, 2, N), grid.encode(3, 3, W),
                                    grid.encode(3, 3, E)]
    with pytest.raises(InputError, match="noise"):
        gw.gridworld_world(grid, noise=1.0)
    with pytest.raises(InputError, match="noise"):
        gw.gridworld_world(grid, noise=-0.1)


def test_noise_frequency_within_binomial_bounds(grid):
    p, n = 0.2, 20_000
    w = gw.gridworld_world(grid, noise=p)
    s = grid.encode(3, 3, N)
    i = s * 3 + F
    lo, hi = w.offsets[i], w.offsets[i + 1]
    rng = np.random.default_rng(12345)
    k = lo + np.searchsorted(np.cumsum(w.prob[lo:hi]), rng.random(n), side="right")
    intended = int(np.sum(w.next_state[k] == grid.encode(3, 2, N)))
    low, high = binom.ppf([1e-6, 1 - 1e-6], n, 1 - p)
    assert low <= intended <= high
    left = int(np.sum(w.next_state[k] == grid.encode(3, 3, W)))
    low, high = binom.ppf([1e-6, 1 - 1e-6], n, p / 2)
    assert low <= left <= high


def test_target_view_hand_checked(grid):
    view = gw.target_view(grid, grid.encode(0, 9, N))
    expected = [[1, 1, 0, 0, 1],
                [1, 1, 0, 0, 1],
                [1, 1, 0, 0, 0],
                [1, 1, 1, 1, 1],
                [1, 1, 1, 1, 1]]
    assert view.tolist() == expected
    view = gw.target_view(grid, grid.encode(3, 3, W))  # rows y = 1..5, columns x = 1..5
    expected = [[1, 1, 0, 0, 0],
                [1, 0, 0, 0, 0],
                [1, 0, W, 1, 0],
                [0, 0, 0, 1, 1],
                [0, 0, 0, 0, 0]]
    assert view.tolist() == expected


def test_default_map_target_has_no_aliasing(grid, world):
    world2, perceptions = gw.gridworld_case()
    assert world2.n_states == world.n_states == 312
    for key in ("source", "target"):
        p = perceptions[key]
        assert p.n_ids == 312 and not p.aliasing().has_aliasing
        assert not p.aliasing(decision_states(world)).has_aliasing
    assert perceptions["target"].reading(grid.encode(0, 9, N)).shape == (5, 5)
    assert perceptions["source"].reading(grid.encode(4, 7, S)).tolist() == [4, 7, S]


def test_open_field_has_aliasing():
    text = "\n".join(["......G"] + ["......."] * 6)
    grid = gw.GridMap.from_text(text)
    rep = gw.target_perception(grid).aliasing()
    # per heading: the 3x3 interior cells (x, y in 2..4) see one all-free view, and each side
    # of the field has two lines of 3 cells sharing a view (8 more groups)
    assert rep.n_aliased_ids == 4 * 9
    assert rep.groups[int(gw.target_perception(grid).percept[grid.encode(2, 2, N)])] == tuple(
        sorted(grid.encode(x, y, N) for x in range(2, 5) for y in range(2, 5)))


def test_make_world_and_case():
    assert make_world("gridworld").n_states == 312
    w, per = make_case("gridworld", noise=0.1)
    assert len(w.outcomes(0, 0)) == 3 and set(per) == {"source", "target"}
    assert make_case("gridworld", rewards="paper")[0].n_states == 312
    with pytest.raises(InputError, match="rewards"):
        make_case("gridworld", rewards="gymnasium")
    with pytest.raises(InputError, match="no option map_path"):
        make_case("taxi", map_path="x.txt")
    with pytest.raises(InputError, match="world must be one of"):
        make_case("maze")


def test_custom_rewards(grid):
    w = gw.gridworld_world(grid, rewards=gw.GridRewards(step=-2.0, bump=-5.0, goal=1.0))
    assert only(w, grid.encode(0, 0, N), F)[2] == -5.0
    assert only(w, grid.encode(3, 3, N), L)[2] == -2.0
    assert only(w, grid.encode(9, 1, N), F)[2] == 1.0


# ---------------------------------------------------------------------- map files
def test_user_map_file(tmp_path):
    path = tmp_path / "small.txt"
    path.write_text("..G\n.#.\n...\n\n")
    grid = gw.load_map(path)
    assert grid.name == "small.txt" and grid.shape == (3, 3) and grid.goal == (0, 2)
    assert grid.n_states == 32
    w, per = gw.gridworld_case(path)
    assert w.n_states == 32 and per["target"].n_ids <= 32


@pytest.mark.parametrize(("text", "message"), [
    ("", "is empty"),
    ("\n  \n", "is empty"),
    ("...G\n...\n", "ragged: row 1 has 3 cells, row 0 has 4"),
    ("..G\n\n...\n", "ragged: row 1 has 0 cells"),
    ("..G\n.x.\n", "row 1, column 1: unknown character 'x'"),
    ("...\n...\n", "no goal"),
    ("G.G\n...\n", "2 goals at"),
    ("..#G\n...#\n", "enclosed"),
    ("...#G\n...#.\n", "cannot reach the goal"),
    ("#G#\n###\n...\n", "enclosed"),
    ("G", "at least one free cell"),
])
def test_malformed_maps(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        gw.load_map(path)


def test_missing_and_binary_map_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        gw.load_map(tmp_path / "nope.txt")
    bad = tmp_path / "bin.txt"
    bad.write_bytes(b"\xff\xfe..")
    with pytest.raises(InputError, match="UTF-8"):
        gw.load_map(bad)


def test_text_rendering(grid):
    text = gw.gridworld_text(grid, grid.encode(0, 9, E))
    assert text.splitlines()[9] == ">....#...."
    assert gw.gridworld_text(grid) == DEFAULT_MAP


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 6), st.integers(2, 6), st.data())
def test_random_maps_give_valid_worlds(h, w, data):
    cells = data.draw(st.lists(st.sampled_from("..#"), min_size=h * w, max_size=h * w))
    cells[w - 1] = "G"
    text = "\n".join("".join(cells[r * w:(r + 1) * w]) for r in range(h))
    try:
        grid = gw.GridMap.from_text(text)
    except InputError:
        return
    world = gw.gridworld_world(grid, noise=0.1)
    assert world.n_states == 4 * grid.n_cells
    ns = world.next_state.reshape(grid.n_states, 3, 3)  # (s, chosen a, executed b)
    for s in range(grid.n_states):
        x, y, _ = grid.decode(s)
        for b in (L, R):  # turns keep the cell
            x2, y2, _ = grid.decode(int(ns[s, 0, b]))
            assert (x2, y2) == (x, y)
        x2, y2, h2 = grid.decode(int(ns[s, 0, F]))  # a move changes one coordinate by <= 1
        assert abs(x2 - x) + abs(y2 - y) <= 1 and h2 == grid.decode(s)[2]
    perception = gw.target_perception(grid)
    rep = perception.aliasing()
    assert rep.n_aliased_states + rep.n_ids - rep.n_aliased_ids == grid.n_states
