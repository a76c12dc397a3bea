"""Gymnasium envs over a finite world seen through one perception.

:class:`FiniteWorldEnv` wraps any :class:`~fconcepts.worlds.base.FiniteWorld` with a
:class:`~fconcepts.perception.Perception`: its observation is the agent's id (``Discrete``) or
its raw sensor reading (``Box``), and ``step`` samples the world's outcome lists with the env's
``np_random``. :class:`GridWorldEnv` and :class:`TaxiEnv` are the paper's two case studies,
registered as ``fconcepts/GridWorld-v0`` and ``fconcepts/Taxi-v0`` by :func:`register_envs`
(called on ``import fconcepts.worlds``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fconcepts.errors import require
from fconcepts.perception import Perception
from fconcepts.worlds import gridworld, taxi
from fconcepts.worlds.base import FiniteWorld

__all__ = ["ENV_IDS", "FiniteWorldEnv", "GridWorldEnv", "TaxiEnv", "register_envs"]

OBSERVATIONS = ("id", "reading")
MAX_EPISODE_STEPS = 1000  # SPEC 2: the step cap of the paper's worlds
ENV_IDS = {
    "fconcepts/GridWorld-v0": "fconcepts.worlds.gym_env:GridWorldEnv",
    "fconcepts/Taxi-v0": "fconcepts.worlds.gym_env:TaxiEnv",
}


class FiniteWorldEnv(gym.Env):
    """A finite world seen through one perception, as a Gymnasium env.

    Parameters
    ----------
    world : FiniteWorld
        The dynamics, rewards and start distribution.
    perception : Perception
        What the agent observes; defined on all ``world.n_states`` states.
    observation : {"id", "reading"}
        ``"id"``: the agent's state id, ``Discrete(perception.n_ids)``; ``"reading"``: the raw
        sensor reading, a ``Box`` of the readings' shape bounded by the smallest and largest
        entry of any reading (the perception must keep its readings).
    render_mode : {None, "ansi", "rgb_array"}
        ``"ansi"`` returns a text picture; ``"rgb_array"`` needs a subclass that draws.

    Notes
    -----
    ``reset(options={"state": s})`` starts in world state ``s`` instead of sampling the start
    distribution. ``info`` holds the world state (``"state"``) and the probability of the
    sampled outcome (``"prob"``).
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, world: FiniteWorld, perception: Perception, observation: str = "id",
                 render_mode: str | None = None) -> None:
        require(perception.n_states == world.n_states,
                f"perception {perception.name!r} covers {perception.n_states} states, the world "
                f"{world.n_states}")
        require(observation in OBSERVATIONS,
                f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        require(render_mode is None or render_mode in self.metadata["render_modes"],
                f"render_mode must be one of {self.metadata['render_modes']} or None, got "
                f"{render_mode!r}")
        self.world, self.perception = world, perception
        self.observation, self.render_mode = observation, render_mode
        self.action_space = spaces.Discrete(world.n_actions)
        self.observation_space = self._make_observation_space()
        self._start_cdf = np.cumsum(world.start)
        self.state: int | None = None
        self.last_action: int | None = None

    def _make_observation_space(self) -> spaces.Space:
        if self.observation == "id":
            return spaces.Discrete(self.perception.n_ids)
        readings = self.perception.readings
        require(readings is not None, f"observation='reading' needs a perception with readings; "
                                      f"{self.perception.name!r} has none")
        dtype = np.int64 if np.issubdtype(readings.dtype, np.integer) else np.float64
        # One bound for all entries: per-entry bounds would be degenerate (low == high) for
        # entries that never change, such as the taxi view's centre.
        low, high = dtype(readings.min()), dtype(readings.max())
        return spaces.Box(low=low, high=high, shape=readings.shape[1:], dtype=dtype)

    def observe(self, s: int) -> int | np.ndarray:
        """The observation of world state ``s``: its id or a copy of its reading."""
        if self.observation == "id":
            return int(self.perception.percept[s])
        return np.array(self.perception.readings[s], dtype=self.observation_space.dtype)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int | np.ndarray, dict[str, Any]]:
        """Start an episode from the world's start distribution (or ``options["state"]``)."""
        super().reset(seed=seed)
        if options is not None and options.get("state") is not None:
            s = int(options["state"])
            require(0 <= s < self.world.n_states,
                    f"options['state'] must be a world state in [0, {self.world.n_states})")
        else:
            # scaling by the last cdf value keeps u below it despite rounding, so that a
            # zero-probability state past the last positive one is never drawn
            u = self.np_random.random() * self._start_cdf[-1]
            s = int(np.searchsorted(self._start_cdf, u, side="right"))
        self.state, self.last_action = s, None
        return self.observe(s), {"state": s, "prob": 1.0}

    def step(self, action: int | np.integer) -> tuple[int | np.ndarray, float, bool, bool,
                                                      dict[str, Any]]:
        """Take ``action``: sample one outcome of ``(state, action)`` with ``np_random``."""
        if self.state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = int(action)
        require(self.action_space.contains(a),
                f"action must be in [0, {self.world.n_actions}), got {action!r}")
        w = self.world
        i = self.state * w.n_actions + a
        lo, hi = int(w.offsets[i]), int(w.offsets[i + 1])
        cdf = np.cumsum(w.prob[lo:hi])
        k = lo + min(int(np.searchsorted(cdf, self.np_random.random() * cdf[-1], side="right")),
                     hi - lo - 1)
        self.state, self.last_action = int(w.next_state[k]), a
        info = {"state": self.state, "prob": float(w.prob[k])}
        return self.observe(self.state), float(w.reward[k]), bool(w.terminal[k]), False, info

    def render(self) -> str | np.ndarray | None:
        """Render the current state: text for ``"ansi"``, an RGB image for ``"rgb_array"``."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='ansi' or "
                            "'rgb_array' when making the env")
            return None
        if self.state is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self.render_mode == "ansi":
            return self._render_text(self.state)
        return self._render_rgb(self.state)

    def _render_text(self, s: int) -> str:
        return (f"{self.world.name}: world state {s}, {self.perception.name} id "
                f"{int(self.perception.percept[s])}\n")

    def _render_rgb(self, s: int) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} cannot draw rgb_array frames")


class GridWorldEnv(FiniteWorldEnv):
    """The paper's grid world (section 7.1).

    ## Description
    The agent walks a grid with obstacles to the goal cell (top-right corner of the default
    map, which is shipped in ``fconcepts/worlds/maps/default.txt``). Maps are ASCII files:
    ``#`` obstacle, ``.`` free, ``G`` goal.

    ## Action Space
    ``Discrete(3)``: 0 forward, 1 turn left 90 degrees, 2 turn right 90 degrees.

    ## Observation Space
    World state ``s = 4 * cell + heading`` (free cells numbered row-major, heading 0 north,
    1 east, 2 south, 3 west). The observation depends on ``perception``: ``"target"`` (default)
    is the 5x5 north-up obstacle matrix centred on the agent (1 = obstacle or outside the grid)
    with the heading in its centre; ``"source"`` is ``(x, y, heading)``. With
    ``observation="id"`` (default) the agent's dense id, ``Discrete(n_ids)``; with
    ``observation="reading"`` the matrix itself, ``Box(0, 3, (5, 5), int64)`` (or
    ``Box(0, max(H, W) - 1, (3,), int64)`` for the source).

    ## Starting State
    Uniform over every free non-goal cell and every heading.

    ## Rewards
    -1 for a move or a turn, -10 for moving into an obstacle or the border (the agent stays),
    +100 for entering the goal.

    ## Episode End
    Termination: the agent enters the goal. Truncation: 1000 steps (registration).

    ## Arguments
    ``gym.make("fconcepts/GridWorld-v0", map_path=None, perception="target",
    observation="id", noise=0.0, render_mode=None)``; ``noise`` is the probability that one
    of the two other actions (uniformly) is executed instead of the chosen one.

    ## References
    M. Nili Ahmadabadi, A. Mousavi et al., "Hierarchical functional concepts for knowledge
    transfer among reinforcement learning agents", Iranian Journal of Fuzzy Systems 12(5),
    2015, section 7.1 and Fig. 3.

    ## Version History
    * v0: Initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, map_path: str | Path | None = None,
                 perception: str = "target", observation: str = "id",
                 noise: float = 0.0) -> None:
        self.grid = gridworld.load_map(map_path)
        world = gridworld.gridworld_world(self.grid, noise=noise)
        percepts = {"source": gridworld.source_perception, "target": gridworld.target_perception}
        require(perception in percepts, f"perception must be 'source' or 'target', got "
                                        f"{perception!r}")
        super().__init__(world, percepts[perception](self.grid), observation, render_mode)

    def _render_text(self, s: int) -> str:
        x, y, h = self.grid.decode(s)
        last = "" if self.last_action is None else \
            f"  ({gridworld.ACTION_NAMES[self.last_action]})"
        return (gridworld.gridworld_text(self.grid, s)
                + f"\nx={x} y={y} heading={gridworld.HEADINGS[h]}{last}\n")

    def _render_rgb(self, s: int) -> np.ndarray:
        from fconcepts.worlds.render import world_rgb  # matplotlib only when drawing

        return world_rgb("gridworld", s, self.grid)


class TaxiEnv(FiniteWorldEnv):
    """The paper's taxi problem (section 7.2), on Gymnasium's Taxi-v4 layout.

    ## Description
    A 5x5 grid with walls and four stands R (0, 0), G (0, 4), Y (4, 0), B (4, 3). The taxi
    drives to the passenger's stand, picks the passenger up, drives to the destination stand
    and drops the passenger off. Actions fail with probability ``noise`` (0.1): one of the five
    other actions, chosen uniformly, is executed instead.

    ## Action Space
    ``Discrete(6)``: 0 south, 1 north, 2 east, 3 west, 4 pickup, 5 dropoff (Gymnasium's order).

    ## Observation Space
    World state ``((row * 5 + col) * 5 + passenger) * 4 + destination``, exactly Gymnasium's
    encoding (passenger 0..3 at a stand, 4 in the taxi). ``perception="target"`` (default) is
    the agent-centred sensor: a 34-vector of the 5x5 matrix centred on the taxi (1 = outside
    the grid), the blocked bits of moving south/north/east/west, whether the passenger rides,
    and the row/column offsets to the passenger ((0, 0) while riding) and to the destination;
    ``perception="source"`` is ``(row, col, passenger, destination)``. With
    ``observation="id"`` (default) the agent's dense id, ``Discrete(n_ids)``; with
    ``observation="reading"`` the vector itself, ``Box(-4, 4, (34,), int64)``.

    ## Starting State
    Gymnasium's: uniform over the 300 states with the passenger at a stand that is not the
    destination.

    ## Rewards
    ``rewards="paper"`` (default): -5 for bumping into a wall or the border, +100 for a
    successful pickup, +100 for the delivery, -10 for a pickup or dropoff at a wrong place
    (any dropoff but at the destination; nothing changes), -1 otherwise.
    ``rewards="gymnasium"``: Gymnasium's rules and rewards exactly (-1 per step, +20 delivery,
    -10 illegal pickup/dropoff, a dropoff at another stand lets the passenger out there).

    ## Episode End
    Termination: the passenger is dropped off at the destination. Truncation: 1000 steps
    (registration).

    ## Arguments
    ``gym.make("fconcepts/Taxi-v0", perception="target", observation="id", noise=0.1,
    rewards="paper", render_mode=None)``.

    ## References
    M. Nili Ahmadabadi, A. Mousavi et al., "Hierarchical functional concepts for knowledge
    transfer among reinforcement learning agents", Iranian Journal of Fuzzy Systems 12(5),
    2015, section 7.2 and Fig. 7. T. G. Dietterich, "Hierarchical reinforcement learning with
    the MAXQ value function decomposition", JAIR 13, 2000.

    ## Version History
    * v0: Initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, perception: str = "target",
                 observation: str = "id", noise: float = 0.1, rewards: str = "paper") -> None:
        world = taxi.taxi_world(noise=noise, rewards=rewards)
        percepts = {"source": taxi.source_perception, "target": taxi.target_perception}
        require(perception in percepts, f"perception must be 'source' or 'target', got "
                                        f"{perception!r}")
        super().__init__(world, percepts[perception](), observation, render_mode)

    def _render_text(self, s: int) -> str:
        last = "" if self.last_action is None else f"  ({taxi.ACTION_NAMES[self.last_action]})"
        return taxi.taxi_text(s) + last + "\n"

    def _render_rgb(self, s: int) -> np.ndarray:
        from fconcepts.worlds.render import world_rgb  # matplotlib only when drawing

        return world_rgb("taxi", s)


def register_envs() -> None:
    """Register ``fconcepts/GridWorld-v0`` and ``fconcepts/Taxi-v0`` (once) with Gymnasium."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point,
                         max_episode_steps=MAX_EPISODE_STEPS)
