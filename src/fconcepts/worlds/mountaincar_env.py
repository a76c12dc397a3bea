"""Our Mountain Car sensors on Gymnasium's own car: an ``ObservationWrapper`` (issue 15).

:class:`SensorObservation` replaces ``MountainCar-v0``'s float32 observation by a sensor's id
of the car's float64 state (``env.unwrapped.state``), so that its ids equal the kernel's on the
same state (:mod:`fconcepts._kernels.world` reads the same float64 numbers through the same
edges). :func:`sensor_env` makes one for any sensor of the case.

Example::

    from fconcepts.worlds.mountaincar_env import sensor_env
    env = sensor_env("physical")              # Discrete(80) observations
    obs, info = env.reset(seed=0)             # info["position"], info["velocity"]: float64
"""

from __future__ import annotations

from bisect import bisect_right
from typing import Any

import gymnasium as gym
import numpy as np

from fconcepts.errors import require
from fconcepts.worlds.mountaincar_sensors import AxisSensor


class SensorObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """A Mountain Car env observed through an axis-aligned sensor.

    ## Observation Space
    ``Discrete(sensor.n_ids)``: the sensor's id of the car's float64 (position, velocity).
    ``info`` gains ``position`` and ``velocity`` (float64) after ``reset`` and ``step``.

    ## Arguments
    ``SensorObservation(env, sensor)``: ``env`` a ``MountainCar-v0`` env (any wrappers
    around it), ``sensor`` an :class:`~fconcepts.worlds.mountaincar_sensors.AxisSensor`
    (:func:`fconcepts.worlds.mountaincar.sensors`, or one relabelled to an agent's ids).

    ## References
    Mousavi et al., "Hierarchical functional concepts for knowledge transfer among
    reinforcement learning agents" (2015), section 3: a continuous perceptual space sampled
    into an agent's discrete states.

    ## Version History
    * v0: Initial version.
    """

    def __init__(self, env: gym.Env, sensor: AxisSensor) -> None:
        require(isinstance(sensor, AxisSensor),
                f"sensor must be a fconcepts AxisSensor, got {type(sensor).__name__}")
        require(hasattr(env.unwrapped, "goal_position") and hasattr(env.unwrapped, "force"),
                "SensorObservation wraps Gymnasium's MountainCar-v0 (gym.make('MountainCar-v0'))"
                f", got {env.unwrapped}")
        gym.utils.RecordConstructorArgs.__init__(self, sensor=sensor)
        gym.ObservationWrapper.__init__(self, env)
        self.sensor = sensor
        # the same comparisons as searchsorted(side="right") on float64, without numpy's
        # per-call cost (Python floats are float64)
        self._pos = sensor.pos_edges.tolist()
        self._vel = sensor.vel_edges.tolist()
        self._ids = sensor.ids.tolist()
        self.observation_space = gym.spaces.Discrete(sensor.n_ids)

    def state(self) -> tuple[float, float]:
        """The car's float64 (position, velocity)."""
        x, v = self.env.unwrapped.state
        return float(x), float(v)

    def observation(self, observation: Any) -> int:
        """The sensor's id of the car's float64 state (not of the float32 ``observation``)."""
        x, v = self.state()
        return self._ids[bisect_right(self._pos, x)][bisect_right(self._vel, v)]

    def reset(self, **kwargs: Any) -> tuple[int, dict]:
        obs, info = super().reset(**kwargs)
        return obs, {**info, **dict(zip(("position", "velocity"), self.state(), strict=True))}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict]:
        obs, r, term, trunc, info = super().step(action)
        info = {**info, **dict(zip(("position", "velocity"), self.state(), strict=True))}
        return obs, r, term, trunc, info


def sensor_env(sensor: str | AxisSensor = "grid", source_bins: int = 20,
               **make_kwargs: Any) -> SensorObservation:
    """Gymnasium's ``MountainCar-v0`` (its 200-step limit) through one of the case's sensors
    (``"source"``, ``"grid"``, ``"physical"``) or a given one."""
    if not isinstance(sensor, AxisSensor):
        from fconcepts.worlds.mountaincar import sensors

        known = sensors(source_bins)
        require(sensor in known, f"sensor must be one of {', '.join(known)} or an AxisSensor, "
                                 f"got {sensor!r}")
        sensor = known[sensor]
    return SensorObservation(gym.make("MountainCar-v0", **make_kwargs), sensor)


def greedy_in_gymnasium(env: SensorObservation, Q: np.ndarray, episodes: int = 100,
                        seed: int = 0) -> tuple[float, float]:
    """Run ``argmax Q[id]`` (ties: lowest action) in ``env`` for ``episodes`` episodes (the
    first reset seeded by ``seed``, the others continuing its stream); returns the success
    rate (terminated, not truncated) and the mean steps of the successful episodes (NaN if
    none)."""
    Q = np.asarray(Q, dtype=np.float64)
    require(Q.ndim == 2 and Q.shape[0] == env.observation_space.n,
            f"Q must have one row per id of the sensor ({env.observation_space.n}), got "
            f"{Q.shape}")
    policy = Q.argmax(axis=1)
    wins, steps = 0, []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        t, term, trunc = 0, False, False
        while not (term or trunc):
            obs, _, term, trunc, _ = env.step(int(policy[obs]))
            t += 1
        if term:
            wins += 1
            steps.append(t)
    return wins / episodes, float(np.mean(steps)) if steps else float("nan")
