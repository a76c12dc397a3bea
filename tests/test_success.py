"""Success is the goal reached, not any terminal state (issue 13): the world's predicate, the
greedy roll-outs that count it, Gymnasium's default rule, the built-in cases' predicates, and the
source's training steps."""

import gymnasium as gym
import numpy as np
import pytest

from fconcepts.errors import InputError
from fconcepts.evaluation import greedy_check
from fconcepts.experiments import ProtocolConfig, make_case, train_source
from fconcepts.learning import QLearner
from fconcepts.worlds import FiniteWorld, make_world
from fconcepts.worlds import taxi as tx
from fconcepts.worlds.base import NO_SUCCESS_RULE, UNNAMED_SUCCESS_RULE
from fconcepts.worlds.gridmap import load_map
from fconcepts.worlds.gym_bridge import largest_terminal_reward, world_from_gymnasium

# FrozenLake-v1's 8x8 lake (Gymnasium's MAPS["8x8"]), written out so that the test knows it
LAKE_8X8 = ("SFFFFFFF", "FFFFFFFF", "FFFHFFFF", "FFFFFHFF",
            "FFFHFFFF", "FHHFFFHF", "FHFFHFHF", "FFFHFFFG")


@pytest.fixture(scope="module")
def lake():
    env = gym.make("FrozenLake-v1", map_name="8x8")  # slippery by default
    assert tuple("".join(row) for row in env.unwrapped.desc.astype(str)) == LAKE_8X8
    return FiniteWorld.from_gymnasium(env), np.array(list("".join(LAKE_8X8)))


def seeking(world, cells, letters, gamma=0.999):
    """A hand-built Q on the known map: action values of a world paying 1 for entering a cell
    whose letter is one of ``letters`` (and nothing else)."""
    pays = (world.terminal & np.isin(cells[world.next_state], list(letters))).astype(float)
    return FiniteWorld(world.n_states, world.n_actions, world.offsets, world.prob,
                       world.next_state, pays, world.terminal, world.start).value_iteration(gamma)


def endings(world, cells, policy):
    """The letters of the cells in which the episodes of ``policy`` can end, from the start."""
    seen, todo, ends = {0}, [0], set()
    while todo:
        s = todo.pop()
        for p, s2, _, terminal in world.outcomes(s, int(policy[s])):
            if p > 0 and terminal:
                ends.add(str(cells[s2]))
            elif p > 0 and s2 not in seen:
                seen.add(s2)
                todo.append(s2)
    return ends


def test_frozen_lake_hole_is_no_success_and_goal_is(lake):
    world, cells = lake
    ident = np.arange(world.n_states)
    to_hole, to_goal = seeking(world, cells, "H"), seeking(world, cells, "G")
    # the policies' episodes can end only in a hole, resp. only at the goal (slippery moves
    # included): the scores below are no luck of the seed
    assert endings(world, cells, to_hole.argmax(axis=1)) == {"H"}
    assert endings(world, cells, to_goal.argmax(axis=1)) == {"G"}
    hole = greedy_check(world, ident, to_hole, 500, seed=3)
    goal = greedy_check(world, ident, to_goal, 500, seed=3)
    assert hole.success_rate == 0.0 and hole.mean_length < 100  # every episode ended...
    assert goal.success_rate == 1.0 and goal.mean_return == 1.0
    # ...and the old meaning (any terminal state) counted the holes as successes
    assert greedy_check(world.with_success(None), ident, to_hole, 500, seed=3).success_rate == 1
    # the predicate changes no roll-out, only what counts
    old = greedy_check(world.with_success(None), ident, to_goal, 500, seed=3)
    assert (old.mean_return, old.mean_length) == (goal.mean_return, goal.mean_length)


def test_gymnasium_default_rule_frozen_lake(lake):
    world, cells = lake
    assert world.success is not None and not np.any(world.success & ~world.terminal)
    entered = cells[world.next_state]
    # success: exactly the transitions that enter the goal from elsewhere (reward 1)
    np.testing.assert_array_equal(world.success, world.terminal & (world.reward == 1.0))
    assert set(entered[world.success]) == {"G"} and world.success_states().tolist() == [63]
    assert not np.any(world.success & (entered == "H"))
    assert np.any(world.terminal & (entered == "H"))
    assert world.success_rule == ("a terminal transition with the largest terminal reward, 1 "
                                  "(the Gymnasium default rule; terminal rewards: 0, 1)")
    four = FiniteWorld.from_gymnasium(gym.make("FrozenLake-v1", is_slippery=False))
    # 4x4, not slippery: one way in, right from 14 (the cell north of the goal is a hole)
    assert np.flatnonzero(four.success).tolist() == [14 * 4 + 2]


@pytest.mark.parametrize("slippery", [False, True])
def test_gymnasium_default_rule_cliff_walking(slippery):
    """CliffWalking-v1 ends only at its goal, with the step's -1: a rule on the sign of the
    reward would miss it. Its cliff (-100) sends the agent back to the start, no ending."""
    world = world_from_gymnasium(gym.make("CliffWalking-v1", is_slippery=slippery))
    assert world.terminal.any()
    np.testing.assert_array_equal(world.success, world.terminal)
    assert world.success_states().tolist() == [47]  # (3, 11), the goal
    cliff = world.reward == -100.0
    assert cliff.any() and not np.any(world.terminal[cliff])
    assert "largest terminal reward, -1 " in world.success_rule


def test_gymnasium_default_rule_taxi_is_the_delivery():
    env = gym.make("Taxi-v4")
    world = world_from_gymnasium(env)
    np.testing.assert_array_equal(world.success, world.terminal)
    assert set(world.reward[world.success]) == {20.0}
    delivered = [tx.encode(*tx.STANDS[d], d, d) for d in range(4)]
    assert world.success_states().tolist() == sorted(delivered)
    ours = tx.taxi_world(noise=0.0, rewards="gymnasium")
    np.testing.assert_array_equal(world.success, ours.success)


def test_gymnasium_rule_can_be_overridden(lake):
    env = gym.make("FrozenLake-v1", map_name="8x8")
    plain = FiniteWorld.from_gymnasium(env, success="terminal")
    assert plain.success is None and plain.success_rule == NO_SUCCESS_RULE
    np.testing.assert_array_equal(plain.success_outcomes, plain.terminal)
    world, cells = lake
    goal = plain.with_goal(cells == "G", "the goal G reached")
    assert goal.success_rule == "the goal G reached"
    assert goal.success_states().tolist() == [63]
    # with_goal also flags the goal's own absorbing transitions (reward 0), never taken
    np.testing.assert_array_equal(goal.success,
                                  world.terminal & (cells[world.next_state] == "G"))
    with pytest.raises(InputError, match="success must be one of"):
        FiniteWorld.from_gymnasium(env, success="positive")
    no_end = FiniteWorld.from_outcomes([[[(1.0, 0, 1.0, False)]]], [1.0])
    assert largest_terminal_reward(no_end).success.tolist() == [False]


def test_the_predicate_survives_relabelling(lake):
    world, cells = lake
    perm = np.random.default_rng(7).permutation(world.n_states)
    moved = world.relabelled(perm)
    assert moved.success_rule == world.success_rule
    assert moved.success_states().tolist() == sorted(perm[world.success_states()])
    for s in range(world.n_states):
        for a in range(world.n_actions):
            old, new = world.offsets[s * 4 + a], moved.offsets[perm[s] * 4 + a]
            n = world.offsets[s * 4 + a + 1] - old
            np.testing.assert_array_equal(world.success[old:old + n],
                                          moved.success[new:new + n])
    # the same policies score the same through the renumbered world
    inv = np.argsort(perm)  # new state -> old state: the Q row of each
    for letter, rate in (("H", 0.0), ("G", 1.0)):
        q = seeking(world, cells, letter)
        a = greedy_check(world, np.arange(world.n_states), q, 200, seed=5)
        b = greedy_check(moved, inv, q, 200, seed=5)
        assert a == b and a.success_rate == rate
    assert world.with_success(None).relabelled(perm).success is None


def test_success_flags_are_checked():
    world = FiniteWorld.from_outcomes([[[(0.5, 0, 0.0, False), (0.5, 1, 1.0, True)]],
                                       [[(1.0, 1, 0.0, True)]]], [1.0, 0.0])
    assert world.success is None and world.success_rule == NO_SUCCESS_RULE
    assert world.with_success([False, True, False]).success_rule == UNNAMED_SUCCESS_RULE
    with pytest.raises(InputError, match="terminal outcomes only"):
        world.with_success([True, False, False])
    with pytest.raises(InputError, match="shape"):
        world.with_success([True])
    with pytest.raises(InputError, match="with_goal"):
        world.with_success([0, 1, 0])
    with pytest.raises(InputError, match="one line"):
        world.with_success([False, True, False], "two\nlines")
    with pytest.raises(InputError, match="goal states must lie"):
        world.with_goal([2])
    by_ids, by_mask = world.with_goal([1], "one"), world.with_goal(np.array([False, True]))
    np.testing.assert_array_equal(by_ids.success, [False, True, True])
    np.testing.assert_array_equal(by_mask.success, by_ids.success)
    flags = np.array([False, True, False])
    w = world.with_success(flags)
    flags[0] = True  # the world keeps its own copy
    assert not w.success[0] and not w.success.flags.writeable


@pytest.mark.parametrize("name, options", [
    ("gridworld", {}), ("gridworld", {"noise": 0.2}),
    ("taxi", {}), ("taxi", {"noise": 0.0}), ("taxi", {"rewards": "gymnasium"}),
])
def test_builtin_predicates_mark_every_ending(name, options):
    """Grid world: the goal cell; taxi: the delivery. Each is every way an episode ends, so
    every number of the paper's cases stays as it was."""
    world = make_world(name, **options)
    np.testing.assert_array_equal(world.success, world.terminal)
    ends = np.unique(world.next_state[world.terminal])
    if name == "gridworld":
        grid = load_map()
        goal = sorted(grid.goal_states())
        assert world.success_rule == "the goal cell reached"
    else:  # the passenger at its destination, the taxi at that stand
        goal = sorted(tx.encode(*tx.STANDS[d], d, d) for d in range(4))
        assert world.success_rule == "the passenger delivered (dropped off at the destination)"
        assert set(world.reward[world.success]) == {100.0 if "rewards" not in options else 20.0}
    assert world.success_states().tolist() == ends.tolist() == goal


def test_source_steps_are_its_episode_lengths():
    cfg = ProtocolConfig(case="gridworld", runs=1, episodes=1, source_episodes=60,
                         thresholds=(0.3, 0.9))
    world, perceptions = make_case(cfg)
    source = train_source(cfg, world, perceptions)
    again = QLearner(world, perceptions["source"].percept, cfg.learner)
    res = again.learn(cfg.source_episodes, seed=cfg.seeds.source())
    np.testing.assert_array_equal(res.returns, source.returns)  # the source's very run
    assert source.steps == int(res.lengths.sum()) == again.steps_done
    assert source.steps > cfg.source_episodes  # no episode is a single step here


def _pit_case(name, rule):
    """A user case: a corridor of 6 cells from cell 2, a pit at the left end paying 20 and the
    goal at the right end paying 10; both end the episode. ``rule``: the case's own
    predicate (the goal), or None (no predicate)."""
    from fconcepts.cases import Case
    from fconcepts.perception import Perception

    def build():
        n, s = 6, np.arange(6)
        nxt = np.stack([np.maximum(s - 1, 0), np.minimum(s + 1, n - 1)], axis=1)
        rew, term = np.full((n, 2), -1.0), np.zeros((n, 2), bool)
        rew[1, 0], term[1, 0], rew[n - 2, 1], term[n - 2, 1] = 20.0, True, 10.0, True
        for end in (0, n - 1):  # absorbing ends
            nxt[end], rew[end], term[end] = end, 0.0, True
        world = FiniteWorld.from_deterministic(nxt, rew, term, np.eye(n)[2], name="pit")
        if rule is not None:
            world = world.with_goal([n - 1], rule)
        return world, {"source": Perception.from_readings(s[:, None], name="source"),
                       "target": Perception.from_readings(s[::-1, None], name="target")}

    return Case(name=name, description="a pit that pays more than the goal", build=build,
                thresholds=(0.5,), source_episodes=300, action_names=("left", "right"))


def test_a_user_case_gives_its_own_predicate(monkeypatch):
    """The source's convergence check and the optimal policy's count the case's goal: the pit
    pays more, so both policies end there, which is no success; without a predicate it was."""
    from fconcepts import cases

    for name, rule, rate in (("pit_goal", "the right end reached", 0.0),
                             ("pit_plain", None, 1.0)):
        monkeypatch.setitem(cases._REGISTRY, name, _pit_case(name, rule))
        cfg = ProtocolConfig(case=name, runs=1, episodes=1)
        world, perceptions = make_case(cfg)
        assert world.success_rule == (rule or NO_SUCCESS_RULE)
        source = train_source(cfg, world, perceptions)
        assert source.optimal.success_rate == rate and source.greedy.success_rate == rate
        assert source.greedy.mean_return == 19.0 and source.optimal.mean_return == 19.0
