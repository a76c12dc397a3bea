"""Perceptions: dense ids from readings, validation, aliasing reports, decision states."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts.errors import InputError
from fconcepts.perception import AliasingReport, Perception, decision_states
from fconcepts.worlds.base import FiniteWorld


def test_ids_in_order_of_first_appearance():
    p = Perception.from_readings([(1, 2), (0, 0), (1, 2), (5, 5), (0, 0)], name="toy")
    assert p.percept.tolist() == [0, 1, 0, 2, 1]
    assert p.n_ids == 3 and p.n_states == 5 and p.name == "toy"
    assert p.reading(3).tolist() == [5, 5]
    assert p.states_of(0).tolist() == [0, 2]


def test_array_and_scalar_readings():
    views = np.zeros((4, 2, 2), dtype=np.int64)
    views[1, 0, 0] = 1
    views[3, 0, 0] = 1
    p = Perception.from_readings(views)
    assert p.percept.tolist() == [0, 1, 0, 1]
    assert p.reading(1).shape == (2, 2)
    assert Perception.from_readings([3, 3, 1]).percept.tolist() == [0, 0, 1]
    # booleans are readings too; -0.0 and 0.0 are one reading
    assert Perception.from_readings([True, False, True]).percept.tolist() == [0, 1, 0]
    assert Perception.from_readings([[0.0, 1.5], [-0.0, 1.5]]).n_ids == 1


def test_arrays_are_read_only():
    p = Perception.from_readings([(0,), (1,)])
    with pytest.raises(ValueError):
        p.percept[0] = 1


def test_aliasing_report():
    p = Perception.from_readings([(1,), (2,), (1,), (3,), (2,), (1,)], name="toy")
    rep = p.aliasing()
    assert rep.has_aliasing
    assert rep.groups == {0: (0, 2, 5), 1: (1, 4)}
    assert (rep.n_states, rep.n_ids, rep.n_aliased_ids, rep.n_aliased_states) == (6, 3, 2, 5)
    text = str(rep)
    assert "6 world states -> 3 ids" in text and "2 aliased ids covering 5 world states" in text
    assert "id 0: world states 0, 2, 5" in text and "id 1: world states 1, 4" in text
    sub = p.aliasing(states=[0, 1, 3])
    assert not sub.has_aliasing and sub.n_states == 3 and sub.n_ids == 3
    assert str(sub).endswith("no aliasing")
    with pytest.raises(InputError, match="states must be world states"):
        p.aliasing(states=[0, 6])


def test_report_lists_at_most_twenty_groups():
    p = Perception.from_readings([k // 2 for k in range(60)])
    text = str(p.aliasing())
    assert "30 aliased ids" in text and "... and 10 more aliased ids" in text


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"percept": np.zeros((2, 2), int), "n_ids": 1}, "shape"),
    ({"percept": np.array([], int), "n_ids": 1}, "shape"),
    ({"percept": np.array([0.0, 1.0]), "n_ids": 2}, "integer"),
    ({"percept": np.array([0, 2]), "n_ids": 2}, r"lie in \[0, n_ids\)"),
    ({"percept": np.array([0, -1]), "n_ids": 2}, r"lie in \[0, n_ids\)"),
    ({"percept": np.array([0, 2]), "n_ids": 3}, "dense"),
    ({"percept": np.array([0, 0]), "n_ids": 0}, "at least 1"),
    ({"percept": np.array([0, 1]), "n_ids": 2, "readings": np.zeros((3, 2))}, "one row"),
    ({"percept": np.array([0, 1]), "n_ids": 2, "readings": np.zeros((2, 2))}, "disagree"),
])
def test_invalid_perception(kwargs, message):
    with pytest.raises(InputError, match=message):
        Perception(**kwargs)


@pytest.mark.parametrize(("readings", "message"), [
    ([(1, 2), (1,)], "same shape"),
    ([], "at least one"),
    (["a", "b"], "numeric"),
    ([(0.0,), (np.nan,)], "finite"),
])
def test_invalid_readings(readings, message):
    with pytest.raises(InputError, match=message):
        Perception.from_readings(readings)


def test_aliased_readings_may_be_given_with_ids():
    # ids coarser than readings are allowed (an agent that merges readings), not finer
    p = Perception(np.array([0, 0, 1]), 2, readings=np.array([[1], [2], [3]]))
    assert p.aliasing().groups == {0: (0, 1)}


def test_reading_needs_readings_and_a_valid_state():
    p = Perception(np.array([0, 1, 0]), 2)
    with pytest.raises(InputError, match="without readings"):
        p.reading(0)
    with pytest.raises(InputError, match="out of range"):
        Perception.from_readings([1, 2]).reading(2)
    with pytest.raises(InputError, match="out of range"):
        p.states_of(2)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 2)), min_size=1, max_size=40))
def test_ids_dense_and_consistent(readings):
    p = Perception.from_readings(readings)
    ids = p.percept.tolist()
    assert set(ids) == set(range(p.n_ids)) and p.n_ids == len(set(readings))
    # first appearances come in id order
    firsts = [ids.index(k) for k in range(p.n_ids)]
    assert firsts == sorted(firsts)
    # equal readings <=> equal ids
    for i in range(len(readings)):
        for j in range(len(readings)):
            assert (readings[i] == readings[j]) == (ids[i] == ids[j])
    rep = p.aliasing()
    assert isinstance(rep, AliasingReport)
    assert rep.n_states == len(readings) and rep.n_ids == p.n_ids
    assert rep.n_aliased_states + (rep.n_ids - rep.n_aliased_ids) == rep.n_states
    for pid, states in rep.groups.items():
        assert len(states) > 1 and all(ids[s] == pid for s in states)
        assert sorted(states) == [s for s in range(len(ids)) if ids[s] == pid]


def _chain_world():
    # 0 -a0-> 1 -a0-> 2 (terminal outcome), a1 stays; state 3 is never reached and state 2 only
    # through a terminal outcome.
    out = [
        [[(1.0, 1, 0.0, False)], [(1.0, 0, 0.0, False)]],
        [[(0.5, 2, 1.0, True), (0.5, 1, 0.0, False)], [(1.0, 0, 0.0, False)]],
        [[(1.0, 2, 0.0, True)], [(1.0, 3, 0.0, False)]],
        [[(1.0, 3, 0.0, False)], [(1.0, 3, 0.0, False)]],
    ]
    return FiniteWorld.from_outcomes(out, [1.0, 0.0, 0.0, 0.0])


def test_decision_states():
    assert decision_states(_chain_world()).tolist() == [0, 1]
