"""The taxi world (paper 7.2): Gymnasium's Taxi-v4 table, the paper's rules, perceptions."""

import gymnasium
import numpy as np
import pytest
from scipy.stats import binom

from fconcepts.errors import InputError
from fconcepts.perception import decision_states
from fconcepts.worlds import taxi as tx

S_, N_, E_, W_, PICK, DROP = range(6)
R, G, Y, B = range(4)
RIDING = tx.IN_TAXI
enc = tx.encode


@pytest.fixture(scope="module")
def gym_taxi():
    assert gymnasium.__version__ == "1.4.0"  # the table below is Taxi-v4 of this version
    return gymnasium.make("Taxi-v4").unwrapped


@pytest.fixture(scope="module")
def paper():
    return tx.taxi_world(noise=0.0, rewards="paper")


def only(world, s, a):
    (out,) = world.outcomes(s, a)
    return out


def test_layout_matches_gymnasium(gym_taxi):
    assert ["".join(c.decode() for c in row) for row in gym_taxi.desc] == list(tx.MAP)
    assert [tuple(x) for x in gym_taxi.locs] == list(tx.STANDS)
    for s in range(tx.N_STATES):
        assert tx.decode(s) == tuple(gym_taxi.decode(s))
        assert enc(*tx.decode(s)) == s == gym_taxi.encode(*tx.decode(s))


def test_gymnasium_preset_equals_gymnasium_table(gym_taxi):
    world = tx.taxi_world(noise=0.0, rewards="gymnasium")
    for s in range(tx.N_STATES):
        for a in range(6):
            (p, s2, r, term), = gym_taxi.P[s][a]
            assert only(world, s, a) == (p, s2, float(r), term), (s, a)
    np.testing.assert_array_equal(world.start, gym_taxi.initial_state_distrib)


def test_start_distribution():
    start = tx.start_distribution()
    support = np.flatnonzero(start > 0)
    assert support.size == 300
    np.testing.assert_allclose(start[support], 1 / 300)
    for s in support:
        row, col, pas, dest = tx.decode(int(s))
        assert pas < RIDING and pas != dest


def test_decision_states_are_the_400_undelivered_states(paper):
    dec = decision_states(paper)
    expected = [s for s in range(tx.N_STATES) if tx.decode(s)[2] != tx.decode(s)[3]]
    assert dec.tolist() == expected and len(expected) == 400
    assert np.isin(np.flatnonzero(paper.start > 0), dec).all()  # every start state is valid
    noisy = tx.taxi_world()
    assert decision_states(noisy).tolist() == expected


def test_pickup_at_each_stand(paper):
    for k, (row, col) in enumerate(tx.STANDS):
        dest = (k + 1) % 4
        s = enc(row, col, k, dest)
        assert only(paper, s, PICK) == (1.0, enc(row, col, RIDING, dest), 100.0, False)
        other = enc(row, col, (k + 2) % 4, dest)  # passenger waits elsewhere
        assert only(paper, other, PICK) == (1.0, other, -10.0, False)
        riding = enc(row, col, RIDING, dest)  # already in the taxi
        assert only(paper, riding, PICK) == (1.0, riding, -10.0, False)
    s = enc(2, 2, R, B)  # no stand here
    assert only(paper, s, PICK) == (1.0, s, -10.0, False)


def test_dropoff_at_each_stand(paper):
    gym_world = tx.taxi_world(noise=0.0, rewards="gymnasium")
    for k, (row, col) in enumerate(tx.STANDS):
        s = enc(row, col, RIDING, k)
        assert only(paper, s, DROP) == (1.0, enc(row, col, k, k), 100.0, True)
        assert only(gym_world, s, DROP) == (1.0, enc(row, col, k, k), 20.0, True)
        wrong = enc(row, col, RIDING, (k + 1) % 4)  # at another stand than the destination
        assert only(paper, wrong, DROP) == (1.0, wrong, -10.0, False)
        assert only(gym_world, wrong, DROP) == (1.0, enc(row, col, k, (k + 1) % 4), -1.0, False)
        waiting = enc(row, col, k, (k + 1) % 4)  # passenger not in the taxi
        assert only(paper, waiting, DROP) == (1.0, waiting, -10.0, False)
    s = enc(2, 2, RIDING, B)  # no stand here
    assert only(paper, s, DROP) == (1.0, s, -10.0, False)


def test_walls_and_borders(paper):
    # interior walls: | between columns 1-2 in rows 0-1 and between 0-1, 2-3 in rows 3-4
    for row, col, a in [(0, 1, E_), (0, 2, W_), (1, 1, E_), (1, 2, W_), (3, 0, E_), (3, 1, W_),
                        (4, 0, E_), (4, 1, W_), (3, 2, E_), (3, 3, W_), (4, 2, E_), (4, 3, W_)]:
        s = enc(row, col, G, Y)
        assert only(paper, s, a) == (1.0, s, -5.0, False), (row, col, a)
        assert tx.blocked(row, col)[a]
    # borders and corners
    for row, col, a in [(0, 0, N_), (0, 0, W_), (0, 4, N_), (0, 4, E_), (4, 0, S_), (4, 0, W_),
                        (4, 4, S_), (4, 4, E_), (2, 0, W_), (2, 4, E_)]:
        s = enc(row, col, RIDING, B)
        assert only(paper, s, a) == (1.0, s, -5.0, False), (row, col, a)
    # free moves, -1, passenger and destination unchanged
    for a, (row2, col2) in zip(range(4), [(3, 2), (1, 2), (2, 3), (2, 1)], strict=True):
        assert only(paper, enc(2, 2, RIDING, G), a) == (1.0, enc(row2, col2, RIDING, G), -1.0,
                                                         False)
    assert only(paper, enc(0, 0, R, G), E_) == (1.0, enc(0, 1, R, G), -1.0, False)
    assert tx.blocked(2, 2) == (False, False, False, False)


def test_paper_optimal_policy_delivers_from_every_start(paper):
    q = paper.value_iteration(0.9)
    for s0 in np.flatnonzero(paper.start > 0):
        s, done, steps = int(s0), False, 0
        while not done:
            _, s, r, done = only(paper, s, int(np.argmax(q[s])))
            steps += 1
            assert steps <= 25, f"greedy policy from {tx.decode(int(s0))} never delivers"
        assert r == 100.0


def test_noise_outcome_lists():
    world = tx.taxi_world()  # paper defaults: noise 0.1
    assert world.n_outcomes == 500 * 6 * 6
    s = enc(2, 2, R, B)
    outs = world.outcomes(s, N_)
    assert [round(o[0], 12) for o in outs] == [0.02, 0.9, 0.02, 0.02, 0.02, 0.02]
    assert [o[1] for o in outs] == [enc(3, 2, R, B), enc(1, 2, R, B), enc(2, 3, R, B),
                                    enc(2, 1, R, B), s, s]
    assert [o[2] for o in outs] == [-1.0, -1.0, -1.0, -1.0, -10.0, -10.0]
    with pytest.raises(InputError, match="noise"):
        tx.taxi_world(noise=1.0)
    with pytest.raises(InputError, match="rewards must be one of"):
        tx.taxi_world(rewards="dietterich")


def test_noise_frequency_within_binomial_bounds():
    world = tx.taxi_world(noise=0.1)
    s, n = enc(2, 2, R, B), 30_000
    i = s * 6 + N_
    lo, hi = world.offsets[i], world.offsets[i + 1]
    rng = np.random.default_rng(2015)
    k = lo + np.searchsorted(np.cumsum(world.prob[lo:hi]), rng.random(n), side="right")
    north = int(np.sum(world.next_state[k] == enc(1, 2, R, B)))
    low, high = binom.ppf([1e-6, 1 - 1e-6], n, 0.9)
    assert low <= north <= high
    stays = int(np.sum(world.next_state[k] == s))  # pickup or dropoff executed: 2 x 0.02
    low, high = binom.ppf([1e-6, 1 - 1e-6], n, 0.04)
    assert low <= stays <= high


def test_target_reading_hand_checked():
    reading = tx.target_reading(enc(0, 1, RIDING, Y))
    view = reading[:25].reshape(5, 5)
    assert view.tolist() == [[1, 1, 1, 1, 1],
                             [1, 1, 1, 1, 1],
                             [1, 0, 0, 0, 0],
                             [1, 0, 0, 0, 0],
                             [1, 0, 0, 0, 0]]
    assert reading[25:].tolist() == [0, 1, 1, 0,  # blocked: south, north, east, west
                                     1,  # riding
                                     0, 0,  # to the passenger (in the taxi)
                                     4, -1]  # to Y at (4, 0)
    reading = tx.target_reading(enc(3, 3, B, G))
    assert reading[25:].tolist() == [0, 0, 0, 1, 0, 1, 0, -3, 1]
    view = reading[:25].reshape(5, 5)  # rows 1..5, columns 1..5: row 5 and column 5 outside
    assert view[:, 4].tolist() == [1] * 5 and view[4].tolist() == [1] * 5
    assert int(view[:4, :4].sum()) == 0


def test_perceptions_have_no_aliasing(paper):
    world, perceptions = tx.taxi_case()
    dec = decision_states(world)
    for key in ("source", "target"):
        p = perceptions[key]
        assert p.n_ids == 500
        assert not p.aliasing().has_aliasing and not p.aliasing(dec).has_aliasing
    assert perceptions["source"].reading(enc(4, 3, Y, R)).tolist() == [4, 3, Y, R]
    assert perceptions["target"].readings.shape == (500, 34)


def test_text():
    text = tx.taxi_text(enc(2, 2, G, B))
    lines = text.splitlines()
    assert lines[1] == "|R: | : :g|" and lines[3] == "| : :T: : |"
    assert lines[-1] == "passenger at G, destination B"
    assert tx.taxi_text(enc(0, 0, RIDING, Y)).splitlines()[1].startswith("|@:")
    with pytest.raises(InputError, match="out of range"):
        tx.decode(500)
    with pytest.raises(InputError, match="out of range"):
        enc(5, 0, 0, 0)
