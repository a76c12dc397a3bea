"""Gymnasium envs from the case records: ``import fconcepts`` registers the built-in ones in a
fresh interpreter without loading numba, matplotlib, scipy or any world module; the table it
reads agrees with the records; a case of one's own becomes an env through ``CaseEnv``."""

import subprocess
import sys
import textwrap
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from fconcepts import cases
from fconcepts.errors import InputError
from fconcepts.learning import LearnerConfig
from fconcepts.perception import Perception
from fconcepts.worlds import gridworld, taxi
from fconcepts.worlds.base import FiniteWorld
from fconcepts.worlds.gym_env import ENV_IDS, CaseEnv


def test_import_fconcepts_registers_the_envs_in_a_fresh_interpreter(tmp_path):
    code = textwrap.dedent("""
        import sys
        import fconcepts
        heavy = [m for m in ("numba", "matplotlib", "scipy") if m in sys.modules]
        worlds = [m for m in sys.modules if m.startswith("fconcepts.worlds")]
        import gymnasium as gym
        env = gym.make("fconcepts/Taxi-v0")
        obs, info = env.reset(seed=0)
        grid = gym.make("fconcepts/GridWorld-v0", observation="reading")
        print(heavy, worlds, type(env.unwrapped).__name__, env.spec.max_episode_steps,
              grid.observation_space.shape, env.observation_space.contains(obs))
    """)
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["[]", "[]", "TaxiEnv", "1000", "(5,", "5)", "True"]


def test_the_builtin_env_table_agrees_with_the_records():
    records = [cases.get(name) for name in cases.builtin_names()]
    assert cases.BUILTIN_ENVS == {c.env_id: c.env_entry_point for c in records}
    assert ENV_IDS == cases.BUILTIN_ENVS
    for env_id, entry_point in cases.BUILTIN_ENVS.items():
        assert gym.spec(env_id).entry_point == entry_point
    from fconcepts.worlds.gym_env import GridWorldEnv, TaxiEnv  # their old home still works

    assert GridWorldEnv is gridworld.GridWorldEnv and TaxiEnv is taxi.TaxiEnv
    # the envs' truncation mirrors the learner's step cap (kept apart so that import
    # fconcepts loads no kernel): the two may not drift
    from fconcepts.learning import LearnerConfig

    assert cases.MAX_EPISODE_STEPS == LearnerConfig().max_steps
    assert all(gym.spec(i).max_episode_steps == LearnerConfig().max_steps
               for i in cases.BUILTIN_ENVS)


def _corridor(n=4, step=-1.0):
    s = np.arange(n)
    nxt = np.stack([np.maximum(s - 1, 0), np.minimum(s + 1, n - 1)], axis=1)
    rew = np.full((n, 2), step)
    term = np.zeros((n, 2), bool)
    rew[n - 2, 1], term[n - 2, 1] = 5.0, True
    nxt[n - 1], rew[n - 1], term[n - 1] = n - 1, 0.0, True
    world = FiniteWorld.from_deterministic(nxt, rew, term, np.eye(n)[0], name=f"corridor[{n}]")
    return world, {"source": Perception.from_readings(s[:, None], name="source"),
                   "target": Perception.from_readings(np.stack([s % 2, s // 2], 1),
                                                      name="target")}


CORRIDOR = cases.Case(
    name="corridor", description="walk right", build=_corridor,
    options={"n": cases.CaseOption("cells", kind="int")}, action_names=("left", "right"),
    text=lambda state=None, n=4, **_: "".join("A" if i == state else "." for i in range(n)),
    learner=LearnerConfig(max_steps=50), env_id="fcusertest/Corridor-v0")


@pytest.fixture
def corridor_env():
    ids = cases.register_envs(CORRIDOR)
    yield CORRIDOR.env_id
    assert CORRIDOR.env_id in ids
    gym.registry.pop(CORRIDOR.env_id, None)


def test_a_case_of_ones_own_as_an_env(corridor_env):
    env = gym.make(corridor_env, n=5, render_mode="ansi")
    assert env.spec.max_episode_steps == 50  # the case's own step cap
    assert isinstance(env.unwrapped, CaseEnv) and env.unwrapped.world.n_states == 5
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    env.step(1)
    assert env.render() == ".A...  (right)\n"
    obs, _ = gym.make(corridor_env, perception="source", observation="reading").reset(seed=1)
    np.testing.assert_array_equal(obs, [0])
    with pytest.raises(InputError, match="render_mode"):
        CaseEnv(CORRIDOR, render_mode="rgb_array")  # the case does not draw
    with pytest.raises(InputError, match="perception must be one of 'source', 'target'"):
        CaseEnv(CORRIDOR, perception="eyes")
    with pytest.raises(InputError, match="takes no option noise"):
        CaseEnv(CORRIDOR, noise=0.1)


def test_builtin_envs_take_option_and_parameter_names(tmp_path):
    path = tmp_path / "small.txt"
    path.write_text("..G\n.#.\n...\n")
    for kw in ({"map_path": path}, {"map": path}):
        env = gridworld.GridWorldEnv(**kw)
        assert env.world.n_states == 32 and env.grid.name == "small.txt"
        assert env.options["noise"] == 0.0  # the case's default
    with pytest.raises(InputError, match="option map given twice"):
        gridworld.GridWorldEnv(map_path=path, map=path)
    assert taxi.TaxiEnv().options == {"noise": 0.1, "rewards": "paper", "sensor": "agent-centred"}
    assert gym.make("fconcepts/Taxi-v0", noise=0.0).unwrapped.world.n_outcomes == 3000
    assert replace(cases.get("taxi"), name="taxi2").env_id == "fconcepts/Taxi-v0"
