"""Kernels of the Mountain Car case (SPEC 9): its sampled model and cell visits. The car
itself is stepped by :func:`fconcepts._kernels.world.car_step` (the world interface)."""

import numba as nb
import numpy as np

from fconcepts._kernels.learning import _softmax_sample
from fconcepts._kernels.world import car_step, cell, reset, sense, step


@nb.njit(cache=True)
def sample_transitions(params, pos_edges, vel_edges, n_sub, n_actions, out_next, out_done):
    """Step the car from an ``n_sub x n_sub`` lattice of points inside every cell (the
    centres of its sub-cells), for every action: ``out_next[c, a, k]`` the cell reached from
    point ``k`` of cell ``c``, ``out_done`` whether the goal was reached."""
    lo_p = np.empty(pos_edges.shape[0] + 2)
    lo_p[0] = params[2]
    lo_p[1:-1] = pos_edges
    lo_p[-1] = params[3]
    lo_v = np.empty(vel_edges.shape[0] + 2)
    lo_v[0] = -params[4]
    lo_v[1:-1] = vel_edges
    lo_v[-1] = params[4]
    n_v = vel_edges.shape[0] + 1
    xs = np.empty(2)
    for i in range(pos_edges.shape[0] + 1):
        for j in range(n_v):
            c = i * n_v + j
            for u in range(n_sub):
                for v in range(n_sub):
                    k = u * n_sub + v
                    x0 = lo_p[i] + (lo_p[i + 1] - lo_p[i]) * (u + 0.5) / n_sub
                    v0 = lo_v[j] + (lo_v[j + 1] - lo_v[j]) * (v + 0.5) / n_sub
                    for a in range(n_actions):
                        xs[0] = x0
                        xs[1] = v0
                        out_done[c, a, k] = car_step(params, xs, a)
                        out_next[c, a, k] = cell(pos_edges, vel_edges, xs[0], xs[1])


@nb.njit(cache=True)
def cell_visits(world, sensor, Q, tau, n_episodes, max_steps, rng_state, out_visits):
    """Visits of every world cell by ``n_episodes`` episodes of softmax over ``Q`` (of the
    sensor's ids) at temperature ``tau`` from the start distribution (added to
    ``out_visits``); returns the steps taken."""
    m = Q.shape[1]
    xs = np.empty(2)
    buf = np.empty(m)
    total = 0
    for _ in range(n_episodes):
        s_w = reset(world, xs, rng_state)
        for _t in range(max_steps):
            out_visits[s_w] += 1
            a = _softmax_sample(Q[sense(sensor, s_w, xs)], tau, rng_state, buf)
            s_w, r, done, k = step(world, s_w, xs, a, rng_state)
            total += 1
            if done:
                break
    return total


@nb.njit(cache=True)
def trajectory(world, position, velocity, actions, out_states, out_done, out_cells):
    """Step the world from ``(position, velocity)`` by ``actions`` through the world
    interface (:func:`fconcepts._kernels.world.step`), recording after each step the float
    state ``out_states[t]``, the end flag and the cell (a test of the kernel against
    Gymnasium)."""
    xs = np.empty(2)
    xs[0] = position
    xs[1] = velocity
    rng_state = np.zeros(4, np.uint64)  # the car's step draws nothing
    s_w = cell(world.pos_edges, world.vel_edges, position, velocity)
    for t in range(actions.shape[0]):
        s_w, r, done, k = step(world, s_w, xs, actions[t], rng_state)
        out_states[t, 0] = xs[0]
        out_states[t, 1] = xs[1]
        out_done[t] = done
        out_cells[t] = s_w
