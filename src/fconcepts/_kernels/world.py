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
- ``SENSOR_TABLE``: ``id = table[s_w]`` (a ``Perception``'s percept array).

How a world stepped by its own kernel plugs in (the Mountain Car issue, SPEC 9): give it a kind
code (``WORLD_STEPPED = 1``) and its float parameters as a new :class:`World` field (e.g.
``params``: force, gravity, position and velocity bounds, goal), left empty by the table kind.
:func:`state_size` returns 2 for it (position, velocity); :func:`reset` draws the start position
into ``xs[0]``, sets ``xs[1] = 0`` and returns an integer state of its choosing (e.g. 0);
:func:`step` integrates the equations on ``xs`` in place and returns ``(s_w, -1.0, xs[0] >=
goal, -1)``: its outcome index is -1, so outcome counting (the source's tabular model) is off
for it, and :func:`goal_reached` gets its own branch (``xs[0] >= goal``). A sensor kind
``SENSOR_GRID`` with its bin edges as a new :class:`Sensor` field reads ``xs`` in
:func:`sense`. The learner loop, the roll-outs and their signatures do not change.
Anything indexed by an integer world state (pi-reuse, oracle queries, advice scoring) reads
``s_w`` and must be given arrays of that kind's integer states, or stay off.
"""

import numba as nb

from fconcepts._kernels.rng import sample_outcome, sample_start

# World.kind
WORLD_TABLES = 0  # flat outcome lists (SPEC 1)

# Sensor.kind
SENSOR_TABLE = 0  # id = table[s_w]


@nb.njit(cache=True, _nrt=False)
def state_size(world):
    """Length of the float64 state buffer ``xs`` of ``world``'s kind (0 for tables)."""
    if world.kind == WORLD_TABLES:
        return 0
    raise ValueError("unknown world kind")


@nb.njit(cache=True, _nrt=False)
def reset(world, xs, rng_state):
    """A start state drawn from the world's start distribution; returns ``s_w`` (and fills
    ``xs`` for kinds that have a float state)."""
    if world.kind == WORLD_TABLES:
        return sample_start(world.start_cdf, rng_state)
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
    raise ValueError("unknown world kind")
