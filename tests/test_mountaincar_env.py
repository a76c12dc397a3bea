"""The Mountain Car sensors on Gymnasium's car (issue 15): the wrapper passes Gymnasium's
``check_env``, its ids are the kernel's on the same float64 states, and the greedy check
counts Gymnasium's terminations within its 200-step limit."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from fconcepts._kernels.mountaincar import trajectory
from fconcepts.errors import InputError
from fconcepts.learning import world_bundle
from fconcepts.worlds.mountaincar import mountaincar_case, mountaincar_world, perception, sensors
from fconcepts.worlds.mountaincar_env import SensorObservation, greedy_in_gymnasium, sensor_env


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")  # a wrapper
@pytest.mark.parametrize("name", ["source", "grid", "physical"])
def test_the_wrapper_passes_check_env(name):
    env = SensorObservation(gym.make("MountainCar-v0").unwrapped, sensors()[name])
    check_env(env, skip_render_check=True)
    assert env.observation_space.n == sensors()[name].n_ids


@pytest.mark.parametrize("name", ["source", "grid", "physical"])
def test_its_ids_are_the_kernels_on_the_same_states(name):
    world = mountaincar_world()
    percept = perception(world, sensors()[name]).percept
    env = sensor_env(name)
    rng = np.random.default_rng(1)
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        x0, v0 = info["position"], info["velocity"]
        actions = rng.integers(0, 3, 150).astype(np.int64)
        states, done = np.zeros((150, 2)), np.zeros(150, np.bool_)
        cells = np.zeros(150, np.int64)
        trajectory(world_bundle(world), x0, v0, actions, states, done, cells)
        for t, a in enumerate(actions):
            obs, _, term, trunc, info = env.step(int(a))
            assert (info["position"], info["velocity"]) == tuple(states[t])
            assert obs == percept[cells[t]]  # the wrapper's id = the kernel's sensor's id
            if term or trunc:
                break


def test_greedy_in_gymnasium_counts_successes_and_steps():
    env = sensor_env("source")
    right = np.zeros((400, 3))
    right[:, 2] = 1.0  # always push right: never reaches the goal
    assert greedy_in_gymnasium(env, right, 3, seed=0)[0] == 0.0
    # push in the direction of motion: the classic energy-pumping policy reaches the goal
    pump = np.zeros((400, 3))
    s = sensors()["source"]
    v_bin_centre = np.concatenate([[-0.07], s.vel_edges, [0.07]])
    v_bin_centre = (v_bin_centre[:-1] + v_bin_centre[1:]) / 2
    pump[:, 0] = (v_bin_centre < 0)[np.arange(400) % 20]
    pump[:, 2] = (v_bin_centre >= 0)[np.arange(400) % 20]
    rate, steps = greedy_in_gymnasium(env, pump, 10, seed=0)
    assert rate == 1.0 and 80 < steps < 200


def test_bad_input_is_refused():
    with pytest.raises(InputError, match="sensor must be one of"):
        sensor_env("camera")
    with pytest.raises(InputError, match="one row per id"):
        greedy_in_gymnasium(sensor_env("grid"), np.zeros((3, 3)))
    _, p = mountaincar_case()
    assert p["target"].n_ids == sensors()["grid"].n_ids
