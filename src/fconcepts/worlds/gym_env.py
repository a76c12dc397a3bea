"""Gymnasium envs over a finite world seen through one perception.

:class:`FiniteWorldEnv` wraps any :class:`~fconcepts.worlds.base.FiniteWorld` with a
:class:`~fconcepts.perception.Perception`: its observation is the agent's id (``Discrete``) or
its raw sensor reading (``Box``), and ``step`` samples the world's outcome lists with the env's
``np_random``. :class:`CaseEnv` is a case study of the registry (:mod:`fconcepts.cases`) as an
env, drawn and written by its record; a case's own env class (the paper's ``GridWorldEnv`` and
``TaxiEnv``) lives in its module. Every case with an ``env_id`` is registered by
:func:`register_envs` (``import fconcepts`` registers the built-in ones).
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fconcepts import cases
from fconcepts.errors import require
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld

__all__ = ["ENV_IDS", "CaseEnv", "FiniteWorldEnv", "register_envs"]

OBSERVATIONS = ("id", "reading")
MAX_EPISODE_STEPS = cases.MAX_EPISODE_STEPS  # SPEC 2: the step cap of the paper's worlds
#: The built-in cases' env ids and entry points (derived from :data:`fconcepts.cases.BUILTIN_ENVS`).
ENV_IDS = dict(cases.BUILTIN_ENVS)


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


class CaseEnv(FiniteWorldEnv):
    """A case study of the registry as a Gymnasium env: its world seen through one of its
    perceptions, written by the case's ``text`` and drawn by its ``draw``.

    Parameters
    ----------
    case : str or Case
        The case (a name, ``module:name``, or the record itself; :func:`fconcepts.cases.get`).
    render_mode : {None, "ansi", "rgb_array"}
        ``"rgb_array"`` needs a case that draws (``Case.draw``).
    perception : str
        Whose view is observed: ``"target"`` (default) or ``"source"``.
    observation : {"id", "reading"}
        See :class:`FiniteWorldEnv`.
    **options
        The case's world options, by option name or ``build`` parameter (None: the default).

    Attributes
    ----------
    case : Case
        The record.
    options, build_kwargs : dict
        The options resolved (defaults filled) and the keywords of the case's ``build``.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, case: str | cases.Case, render_mode: str | None = None,
                 perception: str = "target", observation: str = "id", **options: Any) -> None:
        self.case = cases.get(case)
        self.options = self.case.resolve(options)
        self.build_kwargs = self.case.build_kwargs(self.options)
        world, percepts = self.case.make(**self.options)
        require(perception in percepts, f"perception must be one of "
                                        f"{', '.join(map(repr, percepts))}, got {perception!r}")
        if self.case.draw is None:  # no picture: text only
            self.metadata = {**self.metadata, "render_modes": ["ansi"]}
        super().__init__(world, percepts[perception], observation, render_mode)

    def _render_text(self, s: int) -> str:
        if self.case.text is None:
            return super()._render_text(s)
        names = self.case.action_names
        last = "" if self.last_action is None else \
            f"  ({names[self.last_action] if names else f'action {self.last_action}'})"
        return self.case.text(s, **self.build_kwargs) + last + "\n"

    def _render_rgb(self, s: int) -> np.ndarray:
        from fconcepts.worlds.render import world_rgb  # matplotlib only when drawing

        return world_rgb(self.case, s, **self.options)


def register_envs(*more: str | cases.Case) -> tuple[str, ...]:
    """Register the cases' envs with Gymnasium (:func:`fconcepts.cases.register_envs`): the
    built-in ones, the registered ones and those of ``more``; returns their ids."""
    return cases.register_envs(*more)


def __getattr__(name: str) -> Any:
    # The built-in cases' env classes, defined here before the case registry, now live in their
    # cases' modules (``fconcepts.worlds.gridworld:GridWorldEnv``); old imports keep working.
    for entry_point in cases.BUILTIN_ENVS.values():
        module, _, attr = entry_point.partition(":")
        if attr == name:
            return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
