"""The world interface of the kernels: reset, step, sense and goal_reached, each an integer
kind switch.

Everything that acts in a world (the learner, :func:`fconcepts._kernels.learning.run_episodes`,
and the greedy roll-outs, :func:`fconcepts._kernels.evaluation.greedy_rollouts`) goes through
these functions, so a new kind of world is one new branch here, never a new loop. A world's
state is an integer ``s_w`` and a float64 buffer ``xs`` beside it (allocated by the caller with
:func:`state_size` entries, updated in place by :func:`reset` and :func:`step`); a sensor maps
``(s_w, xs)`` to the agent's own id.

Kinds that exist:

- ``WORLD_TABLES``: a finite world as flat outcome lists (SPEC 1, :class:`World`'s table
  fields). ``s_w`` is the world state, ``xs`` is empty. :func:`reset` draws one uniform
  number (the start state), :func:`step` one for an ``(s, a)`` with several outcomes and none
  otherwise: the very draws, in the same order, of the kernels before this interface.
  :func:`goal_reached` reads the success flag of the outcome drawn (``World.success``).
- ``WORLD_STEPPED``: Mountain Car (SPEC 9; :mod:`fconcepts.worlds.mountaincar`), the car of
  Gymnasium's ``MountainCar-v0`` stepped on ``xs = (position, velocity)`` in float64 with the
  very operations, in the same order, of Gymnasium's ``step`` (so that its state equals
  ``env.unwrapped.state`` bit for bit). ``s_w`` is the cell of ``xs`` in a product grid of
  inner edges (``World.pos_edges``, ``World.vel_edges``): the common refinement of every
  sensor's cells, so that any sensor is a ``SENSOR_TABLE`` over ``s_w``, exactly.
  :func:`reset` draws one uniform number (the start position); :func:`step` none. Its
  outcome lists are a sampled model of the car (for value iteration and the source's model):
  :func:`step` returns the index of the model's outcome of ``(s_w, a)`` that has the cell and
  the ending reached, or -1 when the model has no such outcome (the learner then counts none).
- ``SENSOR_TABLE``: ``id = table[s_w]`` (a ``Perception``'s percept array).

How a world stepped by its own kernel plugged in (the Mountain Car issue, SPEC 9; the design
as it was planned, kept since it is what was done, but for the sensors): a kind
code (``WORLD_STEPPED = 1``) and its float parameters as a new :class:`World` field (e.g.
``params``: force, gravity, position and velocity bounds, goal), left empty by the table kind.
:func:`state_size` returns 2 for it (position, velocity); :func:`reset` draws the start position
into ``xs[0]``, sets ``xs[1] = 0`` and returns an integer state of its choosing (e.g. 0);
:func:`step` integrates the equations on ``xs`` in place and returns ``(s_w, -1.0, xs[0] >=
goal, -1)``: its outcome index is -1, so outcome counting (the source's tabular model) is off
for it, and :func:`goal_reached` gets its own branch (``xs[0] >= goal``). A sensor kind
``SENSOR_GRID`` with its bin edges as a new :class:`Sensor` field reads ``xs`` in
:func:`sense` (not needed in the end: every sensor's edges are among the world's cell
edges, so a table over ``s_w`` is exact). The learner loop, the roll-outs and their
signatures do not change.
Anything indexed by an integer world state (pi-reuse, oracle queries, advice scoring) reads
``s_w`` and must be given arrays of that kind's integer states, or stay off.
"""

import math

import numba as nb

from fconcepts._kernels.rng import sample_outcome, sample_start, uniform

# World.kind
WORLD_TABLES = 0  # flat outcome lists (SPEC 1)
WORLD_STEPPED = 1  # Mountain Car on its float state (SPEC 9)

# World.params of WORLD_STEPPED: the indices of Gymnasium's constants
P_FORCE, P_GRAVITY, P_MIN_POS, P_MAX_POS, P_MAX_SPEED = 0, 1, 2, 3, 4
P_GOAL_POS, P_GOAL_VEL, P_START_LO, P_START_HI = 5, 6, 7, 8
N_PARAMS = 9

# Sensor.kind
SENSOR_TABLE = 0  # id = table[s_w]


@nb.njit(cache=True, _nrt=False)
def state_size(world):
    """Length of the float64 state buffer ``xs`` of ``world``'s kind (0 for tables)."""
    if world.kind == WORLD_TABLES:
        return 0
    if world.kind == WORLD_STEPPED:
        return 2
    raise ValueError("unknown world kind")


@nb.njit(cache=True, _nrt=False)
def reset(world, xs, rng_state):
    """A start state drawn from the world's start distribution; returns ``s_w`` (and fills
    ``xs`` for kinds that have a float state)."""
    if world.kind == WORLD_TABLES:
        return sample_start(world.start_cdf, rng_state)
    if world.kind == WORLD_STEPPED:
        p = world.params
        lo = p[P_START_LO]
        xs[0] = lo + (p[P_START_HI] - lo) * uniform(rng_state)
        xs[1] = 0.0
        return cell(world.pos_edges, world.vel_edges, xs[0], xs[1])
    raise ValueError("unknown world kind")


@nb.njit(cache=True, _nrt=False)
def step(world, s_w, xs, a, rng_state):
    """Take action ``a`` in state ``(s_w, xs)``; returns ``(s2_w, reward, done, k)``.

    ``k`` is the outcome drawn (tables; -1 for kinds without outcome lists). ``xs`` is
    updated in place to the next state.
    """
    if world.kind == WORLD_TABLES:
        j = s_w * world.n_actions + a
        k = sample_outcome(world.prob, world.offsets[j], world.offsets[j + 1], rng_state)
        return world.next_state[k], world.reward[k], world.terminal[k], k
    if world.kind == WORLD_STEPPED:
        done = car_step(world.params, xs, a)
        s2 = cell(world.pos_edges, world.vel_edges, xs[0], xs[1])
        j = s_w * world.n_actions + a
        k = -1
        for i in range(world.offsets[j], world.offsets[j + 1]):
            if world.next_state[i] == s2 and world.terminal[i] == done:
                k = i
                break
        return s2, -1.0, done, k
    raise ValueError("unknown world kind")


@nb.njit(cache=True, _nrt=False)
def sense(sensor, s_w, xs):
    """The agent's id of world state ``(s_w, xs)`` through ``sensor``."""
    if sensor.kind == SENSOR_TABLE:
        return sensor.table[s_w]
    raise ValueError("unknown sensor kind")


@nb.njit(cache=True, _nrt=False)
def goal_reached(world, s2_w, xs, k):
    """Whether the step that drew outcome ``k`` into ``(s2_w, xs)`` reached the world's goal
    (its success predicate; call it on the step that ends an episode)."""
    if world.kind == WORLD_TABLES:
        return world.success[k]
    if world.kind == WORLD_STEPPED:
        return xs[0] >= world.params[P_GOAL_POS] and xs[1] >= world.params[P_GOAL_VEL]
    raise ValueError("unknown world kind")


@nb.njit(cache=True, _nrt=False, inline="always")
def car_step(p, xs, a):
    """Gymnasium's ``MountainCarEnv.step`` on ``xs = (position, velocity)`` in place, the same
    operations in the same order (its ``velocity += f + g`` adds the sum); returns whether
    the goal is reached (Gymnasium's ``terminated``)."""
    position = xs[0]
    velocity = xs[1]
    velocity += (a - 1) * p[P_FORCE] + math.cos(3 * position) * (-p[P_GRAVITY])
    velocity = min(max(velocity, -p[P_MAX_SPEED]), p[P_MAX_SPEED])  # np.clip
    position += velocity
    position = min(max(position, p[P_MIN_POS]), p[P_MAX_POS])
    if position == p[P_MIN_POS] and velocity < 0:
        velocity = 0.0
    xs[0] = position
    xs[1] = velocity
    return position >= p[P_GOAL_POS] and velocity >= p[P_GOAL_VEL]


@nb.njit(cache=True, _nrt=False, inline="always")
def n_below(edges, x):
    """The number of ``edges`` (sorted) that are ``<= x``: ``searchsorted(edges, x, "right")``."""
    lo = 0
    hi = edges.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if edges[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@nb.njit(cache=True, _nrt=False, inline="always")
def cell(pos_edges, vel_edges, position, velocity):
    """The world state (cell of the product grid of inner edges) of a float state."""
    return n_below(pos_edges, position) * (vel_edges.shape[0] + 1) + n_below(vel_edges, velocity)
