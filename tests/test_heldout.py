"""The held-out worlds (``fconcepts.worlds.heldout``): Gymnasium's CliffWalking-v1 and
FrozenLake-v1 (8x8) as user cases. Their tables and start distributions are Gymnasium's; the
target sensors read what a hand-worked state says and do not alias; the success predicates
are the goals; the learning parameters are what the documented rule gives; they are no
built-in cases; and both run end to end through the command line with either sensor.

No test here reads a transfer condition's result (they are held out): the command-line runs
check shapes, tables and that the two sensors give the same runs."""

import json

import gymnasium as gym
import numpy as np
import pytest

from fconcepts import cases
from fconcepts.cli import main
from fconcepts.evaluation import greedy_check
from fconcepts.learning import LearnerConfig
from fconcepts.perception import Perception, decision_states
from fconcepts.reward_scale import reward_scale_warning
from fconcepts.worlds import heldout as ho
from fconcepts.worlds import heldout_rules as hr

MODULE = "fconcepts.worlds.heldout"
ENVS = {"cliffwalking": lambda: gym.make("CliffWalking-v1"),
        "frozenlake": lambda: gym.make("FrozenLake-v1", map_name="8x8")}
BUILDS = {"cliffwalking": ho.cliffwalking_case, "frozenlake": ho.frozenlake_case}


@pytest.fixture(scope="module")
def worlds():
    """name -> (world, {sensor: perceptions})."""
    out = {}
    for name, build in BUILDS.items():
        per = {}
        for sensor in ho.SENSORS:
            world, per[sensor] = build(sensor)
        out[name] = (world, per)
    return out


# -- the worlds are Gymnasium's ---------------------------------------------------------------

@pytest.mark.parametrize("name", list(ENVS))
def test_the_world_is_gymnasiums_table_and_start(name, worlds):
    world, _ = worlds[name]
    env = ENVS[name]().unwrapped
    S, m = env.observation_space.n, env.action_space.n
    assert (world.n_states, world.n_actions) == (S, m)
    for s in range(S):
        for a in range(m):
            ours = world.outcomes(s, a)
            theirs = [(float(p), int(s2), float(r), bool(t)) for p, s2, r, t in env.P[s][a]]
            assert ours == theirs, (s, a)
    np.testing.assert_array_equal(world.start, env.initial_state_distrib)


def test_the_cliff_map_is_gymnasiums():
    """The copy of the layout the sensors read: -100 exactly for moves into a 'C' cell, the
    start where Gymnasium starts, the goal where its episodes end."""
    env = gym.make("CliffWalking-v1").unwrapped
    layout = np.array([list(r) for r in ho.CLIFF_MAP])
    assert layout.shape == env.shape
    moves = ((-1, 0), (0, 1), (1, 0), (0, -1))  # up, right, down, left
    for s in range(env.observation_space.n):
        row, col = divmod(s, 12)
        for a, (dr, dc) in enumerate(moves):
            r, c = min(max(row + dr, 0), 3), min(max(col + dc, 0), 11)
            (_, s2, reward, end), = env.P[s][a]
            assert (reward == -100) == (layout[r, c] == "C"), (s, a)
            assert end == (layout[r, c] == "G"), (s, a)
            if reward == -100:
                assert s2 == env.start_state_index
    assert layout.ravel()[env.start_state_index] == "S"
    np.testing.assert_array_equal(layout == "C", env._cliff)


def test_the_frozen_map_is_gymnasiums_8x8():
    from gymnasium.envs.toy_text.frozen_lake import MAPS

    assert ho.frozen_map() == tuple(MAPS["8x8"])


def test_success_is_the_goal_not_a_hole(worlds):
    cliff, _ = worlds["cliffwalking"]
    assert cliff.success_states().tolist() == [47]
    np.testing.assert_array_equal(cliff.success, cliff.terminal)  # its one ending: the goal
    assert not cliff.terminal[cliff.reward == -100].any()  # the cliff ends nothing
    lake, _ = worlds["frozenlake"]
    cells = np.array(list("".join(ho.frozen_map())))
    assert lake.success_states().tolist() == [63]
    into_hole = lake.terminal & (cells[lake.next_state] == "H") & (lake.prob > 0)
    assert into_hole.sum() > 0 and not lake.success[into_hole].any()
    into_goal = (cells[lake.next_state] == "G") & (lake.prob > 0)
    # every way into the goal from another cell succeeds (the goal's own self-loops pay 0)
    owner = np.repeat(np.arange(lake.n_states * 4), np.diff(lake.offsets)) // 4
    assert lake.success[into_goal & (owner != 63)].all()
    assert not lake.success[owner == 63].any()
    assert "largest terminal reward, 1 " in lake.success_rule


# -- the sensors --------------------------------------------------------------------------------

def _reading(worlds, name, sensor, state):
    return worlds[name][1][sensor]["target"].reading(state).tolist()


def test_cliff_local_sensor_by_hand(worlds):
    # (3, 0), the start: outside to the west and south, the cliff east, free north
    assert _reading(worlds, "cliffwalking", "local", 36) == [2, 0, 0,
                                                             2, 0, 1,
                                                             2, 2, 2, 0, 11]
    # (2, 5): free all round, the cliff below
    assert _reading(worlds, "cliffwalking", "local", 29) == [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 6]
    # (2, 11): the border east, the cliff south-west, the goal south
    assert _reading(worlds, "cliffwalking", "local", 35) == [0, 0, 2, 0, 0, 2, 1, 3, 2, 1, 0]


def test_cliff_range_sensor_by_hand(worlds):
    # north, east, south, west: (free cells, what ends the ray)
    assert _reading(worlds, "cliffwalking", "range", 36) == [3, 2, 0, 1, 0, 2, 0, 2]
    assert _reading(worlds, "cliffwalking", "range", 29) == [2, 2, 6, 2, 0, 1, 5, 2]
    assert _reading(worlds, "cliffwalking", "range", 35) == [2, 2, 0, 2, 0, 3, 11, 2]
    assert _reading(worlds, "cliffwalking", "range", 0) == [0, 2, 11, 2, 3, 2, 0, 2]


def test_frozen_sensors_by_hand(worlds):
    # (0, 0), the start: the border north and west, ice to the east and south
    assert _reading(worlds, "frozenlake", "local", 0) == [2, 2, 2, 2, 0, 0, 2, 0, 0, 7, 7]
    # (6, 7): holes at (5, 6) and (6, 6), the goal south, the border east
    assert _reading(worlds, "frozenlake", "local", 55) == [1, 0, 2, 1, 0, 2, 0, 3, 2, 1, 0]
    # (3, 4): a hole east (3, 5), two cells south then the hole (6, 4), four cells west
    assert _reading(worlds, "frozenlake", "range", 28) == [3, 2, 0, 1, 2, 1, 4, 2]
    # (7, 6): a hole north (6, 6), the goal east, two cells west then the hole (7, 3)
    assert _reading(worlds, "frozenlake", "range", 62) == [0, 1, 0, 3, 0, 2, 2, 1]


@pytest.mark.parametrize("name", list(BUILDS))
@pytest.mark.parametrize("sensor", ho.SENSORS)
def test_no_sensor_aliases_on_the_decision_states(name, sensor, worlds):
    world, per = worlds[name]
    states = decision_states(world)
    assert states.size == {"cliffwalking": 37, "frozenlake": 53}[name]
    for p in per[sensor].values():
        report = p.aliasing(states)
        assert not report.has_aliasing and report.n_ids == states.size, str(report)
    everywhere = per[sensor]["target"].aliasing()
    if (name, sensor) == ("cliffwalking", "range"):
        # only the cliff cells of columns 2 to 9 read alike, and no agent is ever in them
        assert list(everywhere.groups.values()) == [tuple(range(38, 46))]
        assert not set(range(38, 46)) & set(states.tolist())
    else:
        assert not everywhere.has_aliasing


@pytest.mark.parametrize("name, ids, aliased_ids, aliased_states",
                         [("cliffwalking", 12, 3, 28), ("frozenlake", 37, 7, 23)])
def test_the_view_alone_aliases_hence_the_goal_offset(name, ids, aliased_ids, aliased_states,
                                                      worlds):
    """The docs' numbers for the 3x3 view without the goal offset."""
    world, per = worlds[name]
    view = per["local"]["target"].readings[:, :9]
    report = Perception.from_readings(view).aliasing(decision_states(world))
    assert (report.n_ids, report.n_aliased_ids, report.n_aliased_states) == (
        ids, aliased_ids, aliased_states)


def test_an_unknown_sensor_is_refused():
    with pytest.raises(Exception, match="sensor must be one of local, range"):
        ho.cliffwalking_case("camera")


# -- the rule for the learning parameters ---------------------------------------------------------

def test_exact_success_probability_agrees_with_roll_outs(worlds):
    lake, _ = worlds["frozenlake"]
    q = lake.value_iteration(0.9)
    exact = hr.success_probability(lake, hr.greedy_policy(q))
    sampled = greedy_check(lake, np.arange(64), q, n_episodes=20_000, seed=3).success_rate
    assert abs(exact - sampled) < 4 * np.sqrt(exact * (1 - exact) / 20_000)
    assert 0.7 < exact < 0.8
    # the best policy reaches the goal almost surely within the step cap, and never within
    # 13 steps (every move, slipped or not, goes one cell: 14 are needed)
    assert hr.best_success_probability(lake) > 0.999
    assert hr.best_success_probability(lake, max_steps=13) == 0.0


@pytest.mark.parametrize("name", list(BUILDS))
def test_the_records_learner_is_the_rules(name, worlds):
    world, _ = worlds[name]
    case = getattr(ho, name)
    assert hr.rule_learner(world) == case.learner
    assert reward_scale_warning(world, case.learner) is None
    assert case.thresholds == cases.get("gridworld").thresholds
    gamma, success, best = hr.rule_gamma(world)
    assert gamma == case.learner.gamma and success[gamma] >= best - hr.TOLERANCE
    assert all(p < best - hr.TOLERANCE for g, p in success.items() if g < gamma)


def test_the_rule_on_each_world():
    cliff, _ = ho.cliffwalking_case()
    assert hr.rule_gamma(cliff)[0] == 0.9
    assert ho.cliffwalking.learner == LearnerConfig(gamma=0.9)  # the paper's, but for nothing
    lake, _ = ho.frozenlake_case()
    gamma, success, best = hr.rule_gamma(lake)
    assert gamma == 0.999 and list(success) == [0.9, 0.95, 0.99, 0.999]
    assert success[0.99] < 0.9 < success[0.999]  # a smaller discount takes the risky way
    # the paper's temperatures warn on the lake (values of at most 1), the rule's do not
    assert "near uniform" in reward_scale_warning(lake, LearnerConfig(gamma=0.999))
    q = lake.value_iteration(0.999)[decision_states(lake)]
    spread = (q.max(axis=1) - q.min(axis=1)).max()
    assert ho.frozenlake.learner.tau_min == ho.frozenlake.learner.tau_scale <= spread
    assert spread - ho.frozenlake.learner.tau_min < 0.001


@pytest.mark.parametrize("name", list(BUILDS))
def test_the_records_source_episodes_are_the_rules(name):
    outcome = hr.rule_source_episodes(f"{MODULE}:{name}")
    assert outcome.source_episodes == getattr(ho, name).source_episodes
    last = outcome.source_episodes
    passed = outcome.greedy[last] >= outcome.optimal[last] - hr.TOLERANCE
    assert passed or last == hr.SOURCE_EPISODES[-1]
    for n in outcome.greedy:
        if n < last:
            assert outcome.greedy[n] < outcome.optimal[n] - hr.TOLERANCE


# -- held out, through module:name ------------------------------------------------------------

def test_they_are_no_built_in_cases():
    for name in ("cliffwalking", "frozenlake"):
        assert name not in cases.BUILTIN and name not in cases.builtin_names()
        assert cases.get(f"{MODULE}:{name}") is getattr(ho, name)
        assert "held out" in getattr(ho, name).description
        assert name not in cases.names()


@pytest.mark.parametrize("name", list(BUILDS))
def test_worlds_show(name, capsys):
    state = {"cliffwalking": 24, "frozenlake": 9}[name]
    for sensor in ho.SENSORS:
        assert main(["worlds", "show", f"{MODULE}:{name}", "--sensor", sensor,
                     "--state", str(state)]) == 0
        out = capsys.readouterr().out
        assert f"case options: sensor={sensor}" in out and "learner: the case's own" in out
        assert f"state {state} = (row {state // (12 if name == 'cliffwalking' else 8)}" in out
        assert "warning" not in out
        decisions = {"cliffwalking": 37, "frozenlake": 53}[name]
        assert (f"perception 'target': {decisions} world states -> {decisions} ids; "
                "no aliasing") in out
    text = out.splitlines()
    assert text[1 + state // len(text[1])][state % len(text[1])] == "@"


ARGS = ["--runs", "3", "--episodes", "20", "--conditions", "none,hierarchy,localisation",
        "--no-figures", "--jobs", "1"]
# the lake pays only at its goal: with 200 episodes the source may never see it (no point)
SOURCE = {"cliffwalking": "200", "frozenlake": "2000"}


@pytest.mark.parametrize("name", list(BUILDS))
def test_compare_runs_end_to_end_with_either_sensor(name, tmp_path, capsys):
    runs = {}
    for sensor in ho.SENSORS:
        out = tmp_path / sensor
        assert main(["compare", f"{MODULE}:{name}", *ARGS, "--source-episodes", SOURCE[name],
                     "--option", f"sensor={sensor}", "--out", str(out)]) == 0
        folder = out / name
        protocol = json.loads((folder / "config.json").read_text())["protocol"]
        assert protocol["case"] == f"{MODULE}:{name}" and protocol["sensor"] == sensor
        assert protocol["learner"] == getattr(ho, name).learner.to_dict()
        table = (folder / "compare.md").read_text()
        for cond in ("none", "hierarchy", "localisation"):
            assert f"| `{cond}` |" in table
        with np.load(folder / "results.npz") as z:
            runs[sensor] = {k: z[k] for k in z.files if k != "config_json"}
        assert runs[sensor]["none_returns"].shape == (3, 20)
    capsys.readouterr()
    # neither sensor aliases where an agent acts, and results do not depend on how the
    # target's ids are numbered (SPEC 1): the two sensors give the same runs, bit for bit
    assert runs["local"].keys() == runs["range"].keys()
    for key, value in runs["local"].items():
        np.testing.assert_array_equal(value, runs["range"][key], err_msg=key)
