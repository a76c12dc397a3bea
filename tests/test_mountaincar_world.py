"""Mountain Car (SPEC 9, issue 15): the kernel's car is Gymnasium's ``MountainCar-v0`` bit for
bit, its cells and sampled model are consistent, and the learner runs it."""

import gymnasium as gym
import numpy as np
import pytest

from fconcepts._kernels.mountaincar import trajectory
from fconcepts.learning import QLearner, world_bundle
from fconcepts.worlds.mountaincar import (
    PARAMS,
    model_error,
    mountaincar_case,
    mountaincar_world,
)


@pytest.fixture(scope="module")
def world():
    return mountaincar_world()


def test_the_kernel_steps_gymnasiums_car_bit_for_bit(world):
    env = gym.make("MountainCar-v0").unwrapped
    bundle = world_bundle(world)
    rng = np.random.default_rng(7)
    n_steps, ends = 3000, 0
    for seed in range(40):
        env.reset(seed=seed)
        x0, v0 = (float(z) for z in env.state)
        # biased random actions, so that some trajectories reach the goal and the left wall
        bias = rng.uniform(0.2, 0.8)
        actions = np.where(rng.random(n_steps) < bias, 2, 0).astype(np.int64)
        actions[rng.random(n_steps) < 0.2] = 1
        states = np.zeros((n_steps, 2))
        done = np.zeros(n_steps, np.bool_)
        cells = np.zeros(n_steps, np.int64)
        trajectory(bundle, x0, v0, actions, states, done, cells)
        for t in range(n_steps):
            _, r, term, trunc, _ = env.step(int(actions[t]))
            want = np.array(env.state, dtype=np.float64)
            assert np.array_equal(states[t], want), (seed, t, states[t], want)
            assert bool(done[t]) == term and r == -1.0 and not trunc
            ends += term
        assert np.array_equal(cells, world.cell_of(states[:, 0], states[:, 1]))
    assert ends > 0  # the goal was reached on some trajectories
    assert PARAMS.tolist() == [env.force, env.gravity, env.min_position, env.max_position,
                               env.max_speed, env.goal_position, env.goal_velocity, -0.6, -0.4]


def test_the_left_wall_stops_the_car_as_gymnasium_does(world):
    env = gym.make("MountainCar-v0").unwrapped
    env.reset(seed=0)
    env.state = np.array([-1.19, -0.05])
    states, done, cells = np.zeros((5, 2)), np.zeros(5, np.bool_), np.zeros(5, np.int64)
    trajectory(world_bundle(world), -1.19, -0.05, np.zeros(5, np.int64), states, done, cells)
    env.step(0)
    assert states[0].tolist() == [-1.2, 0.0] == [float(z) for z in env.state]


def test_cells_model_and_start(world):
    w, p = mountaincar_case()
    assert w.n_states == world.n_states == w.shape[0] * w.shape[1]
    # the start: position in [-0.6, -0.4] at velocity 0, one start draw per episode
    starts = np.flatnonzero(w.start)
    x, v = w.cell_centres()
    bp, _ = w.cell_bounds()
    assert np.isclose(w.start.sum(), 1.0) and np.all(np.abs(v[starts]) < 0.002)
    assert x[starts].min() > -0.61 and x[starts].max() < -0.39
    # every outcome ends the episode exactly when the next cell lies past the goal
    assert np.all(w.reward == -1.0)
    ends = w.terminal
    assert np.all(x[w.next_state[ends]] >= 0.5 - np.diff(bp).max())
    err = model_error(w, n=4000)
    assert err["covered"] > 0.9 and 0 <= err["tv"] < 0.2


def test_the_learner_and_the_rollouts_run_the_car():
    w, p = mountaincar_case()
    from fconcepts.learning import LearnerConfig

    agent = QLearner(w, p["source"].percept, LearnerConfig(gamma=0.99, max_steps=1000))
    res = agent.learn(30, seed=3, record_outcomes=True)
    assert res.lengths.min() >= 1 and np.all(res.returns == -res.lengths)
    assert res.outcome_counts.sum() > 0.5 * res.lengths.sum()  # the model has most of them
    assert int(res.C.sum()) == int(res.lengths.sum())
    again = QLearner(w, p["source"].percept, LearnerConfig(gamma=0.99, max_steps=1000))
    assert np.array_equal(again.learn(30, seed=3).returns, res.returns)  # seeded
