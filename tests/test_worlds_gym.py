"""Gymnasium envs over the worlds, their registration, and worlds made from Gymnasium envs."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.stats import binom

import fconcepts.worlds  # noqa: F401  (registers the envs)
from fconcepts.errors import InputError
from fconcepts.perception import Perception
from fconcepts.worlds import gridworld as gw
from fconcepts.worlds import taxi as tx
from fconcepts.worlds import world_from_gymnasium
from fconcepts.worlds.base import FiniteWorld
from fconcepts.worlds.gym_env import FiniteWorldEnv, GridWorldEnv, TaxiEnv

IDS = ("fconcepts/GridWorld-v0", "fconcepts/Taxi-v0")


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("perception", ["source", "target"])
@pytest.mark.parametrize("observation", ["id", "reading"])
def test_check_env(env_id, perception, observation):
    env = gym.make(env_id, perception=perception, observation=observation)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.spec.max_episode_steps == 1000


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_with_rendering(env_id):
    check_env(gym.make(env_id, render_mode="rgb_array").unwrapped)


def test_observation_spaces():
    grid_env = GridWorldEnv(observation="reading")
    assert grid_env.observation_space == gym.spaces.Box(0, 3, (5, 5), np.int64)
    assert GridWorldEnv().observation_space == gym.spaces.Discrete(312)
    assert TaxiEnv(observation="reading").observation_space == gym.spaces.Box(-4, 4, (34,),
                                                                              np.int64)
    assert TaxiEnv(perception="source").observation_space == gym.spaces.Discrete(500)
    obs, info = grid_env.reset(seed=3)
    np.testing.assert_array_equal(obs, gw.target_view(grid_env.grid, info["state"]))
    env = TaxiEnv(observation="reading")
    obs, info = env.reset(seed=4)
    np.testing.assert_array_equal(obs, tx.target_reading(info["state"]))


def _run(env, seed, n_steps):
    """(state, action, next state, reward, terminated) of seeded random steps."""
    rng = np.random.default_rng(seed)
    _, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = []
    for _ in range(n_steps):
        s, a = info["state"], int(rng.integers(env.action_space.n))
        obs, r, term, trunc, info = env.step(a)
        assert not trunc and obs == env.perception.percept[info["state"]]
        out.append((s, a, info["state"], r, term))
        if term:
            _, info = env.reset()
    return out


def test_gridworld_env_steps_the_table():
    env = GridWorldEnv()
    world = env.world
    for s, a, s2, r, term in _run(env, 7, 3000):
        (p, t_s2, t_r, t_term), = world.outcomes(s, a)
        assert (s2, r, term) == (t_s2, t_r, t_term)


def test_taxi_env_steps_outcomes_of_the_table():
    env = TaxiEnv()  # noise 0.1: every step must be one of the outcomes of (s, a)
    world = env.world
    steps = _run(env, 11, 3000)
    for s, a, s2, r, term in steps:
        assert (s2, r, term) in {(o[1], o[2], o[3]) for o in world.outcomes(s, a)}
    assert any(term for *_, term in steps)
    assert _run(TaxiEnv(), 11, 300) == steps[:300]  # seeded: reproducible


def test_env_noise_frequency_within_binomial_bounds():
    env = TaxiEnv(noise=0.1)
    s0 = tx.encode(2, 2, 0, 3)
    env.reset(seed=99, options={"state": s0})
    n, north = 5000, 0
    for _ in range(n):
        env.reset(options={"state": s0})
        _, _, _, _, info = env.step(tx.NORTH)
        north += info["state"] == tx.encode(1, 2, 0, 3)
    low, high = binom.ppf([1e-6, 1 - 1e-6], n, 0.9)
    assert low <= north <= high


def test_reset_samples_the_start_distribution():
    env = GridWorldEnv()
    env.reset(seed=0)
    seen = {env.reset()[1]["state"] for _ in range(6000)}
    assert seen == set(np.flatnonzero(env.world.start > 0).tolist())
    env = TaxiEnv()
    env.reset(seed=1)
    seen = {env.reset()[1]["state"] for _ in range(3000)}
    assert seen == set(np.flatnonzero(tx.start_distribution() > 0).tolist())


def test_reset_and_step_errors():
    env = GridWorldEnv()
    with pytest.raises(gym.error.ResetNeeded):
        env.step(0)
    with pytest.raises(InputError, match="options"):
        env.reset(options={"state": 312})
    env.reset(seed=0)
    with pytest.raises(InputError, match="action must be"):
        env.step(3)
    with pytest.raises(InputError, match="perception must be"):
        GridWorldEnv(perception="eyes")
    with pytest.raises(InputError, match="observation must be"):
        TaxiEnv(observation="pixels")
    with pytest.raises(InputError, match="render_mode"):
        TaxiEnv(render_mode="human")


def test_generic_env_over_any_world():
    world = FiniteWorld.from_deterministic(np.array([[1, 0], [1, 1]]), np.array([[1.0, 0], [0, 0]]),
                                           np.array([[True, False], [True, True]]), [1.0, 0.0])
    env = FiniteWorldEnv(world, Perception.from_readings([7, 7]), render_mode="ansi")
    obs, info = env.reset(seed=0)
    assert obs == 0 and info == {"state": 0, "prob": 1.0}
    assert env.step(0)[1:4] == (1.0, True, False)
    assert "world state 1" in env.render()
    with pytest.raises(InputError, match="needs a perception with readings"):
        FiniteWorldEnv(world, Perception(np.array([0, 0]), 1), observation="reading")
    with pytest.raises(InputError, match="covers 3 states"):
        FiniteWorldEnv(world, Perception.from_readings([1, 2, 3]))


def test_render_modes():
    env = gym.make("fconcepts/GridWorld-v0", render_mode="ansi")
    _, info = env.reset(seed=0, options={"state": env.unwrapped.grid.encode(0, 9, 1)})
    text = env.render()
    assert text.splitlines()[9] == ">....#...." and "heading=east" in text
    env = gym.make("fconcepts/Taxi-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env = gym.make("fconcepts/Taxi-v0", render_mode="ansi")
    env.reset(seed=0, options={"state": tx.encode(2, 2, 4, 1)})
    env.unwrapped.step(tx.NORTH)
    assert "@" in env.render()


# ---------------------------------------------------------------------- from Gymnasium
def _assert_world_is_table(world, env):
    P = env.unwrapped.P
    for s in range(world.n_states):
        for a in range(world.n_actions):
            expected = [(float(p), int(s2), float(r), bool(t)) for p, s2, r, t in P[s][a]]
            assert world.outcomes(s, a) == expected


def test_from_gymnasium_taxi():
    env = gym.make("Taxi-v4")
    world = world_from_gymnasium(env)
    assert world.name == "Taxi-v4" and (world.n_states, world.n_actions) == (500, 6)
    _assert_world_is_table(world, env)
    ours = tx.taxi_world(noise=0.0, rewards="gymnasium")
    for field in ("offsets", "prob", "next_state", "reward", "terminal", "start"):
        np.testing.assert_array_equal(getattr(world, field), getattr(ours, field))


def test_from_gymnasium_frozen_lake_slippery():
    env = gym.make("FrozenLake-v1")  # slippery by default: stochastic entries
    world = world_from_gymnasium(env)
    assert (world.n_states, world.n_actions) == (16, 4)
    _assert_world_is_table(world, env)
    assert len(world.outcomes(0, 0)) == 3
    assert world.start.tolist() == [1.0] + [0.0] * 15
    q = world.value_iteration(0.99)
    assert 0.5 < q[0].max() < 0.6  # known optimum of slippery 4x4, gamma 0.99: about 0.54


def test_from_gymnasium_cliff_walking():
    env = gym.make("CliffWalking-v1")
    world = world_from_gymnasium(env, name="cliff")
    assert world.name == "cliff" and (world.n_states, world.n_actions) == (48, 4)
    _assert_world_is_table(world, env)
    assert world.start[36] == 1.0
    assert world.outcomes(36, 1) == [(1.0, 36, -100.0, False)]  # right from start: the cliff


class _CoinStartEnv(gym.Env):
    """Three states; reset picks state 0 or 1 by a fair coin; no start attribute."""

    def __init__(self):
        self.observation_space = gym.spaces.Discrete(3)
        self.action_space = gym.spaces.Discrete(1)
        self.P = {s: {0: [(1.0, 2, 1.0, True)]} for s in range(3)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return int(self.np_random.integers(2)), {}

    def step(self, action):
        return 2, 1.0, True, False, {}


def test_from_gymnasium_start_by_resets():
    n = 400
    world = world_from_gymnasium(_CoinStartEnv(), n_resets=n, seed=5)
    assert world.name == "_CoinStartEnv" and world.start[2] == 0.0
    low, high = binom.ppf([1e-6, 1 - 1e-6], n, 0.5)
    assert low <= world.start[0] * n <= high
    assert world.start[0] + world.start[1] == pytest.approx(1.0)


def test_from_gymnasium_needs_a_table():
    with pytest.raises(InputError, match="Discrete"):
        world_from_gymnasium(gym.make("CartPole-v1"))
    env = gym.make("FrozenLake-v1")
    del env.unwrapped.P
    with pytest.raises(InputError, match="no transition table P"):
        world_from_gymnasium(env)
