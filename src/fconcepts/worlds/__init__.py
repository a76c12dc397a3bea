"""Worlds: finite MDPs stored as outcome tables, and the paper's case studies.

``make_case(name)`` gives a case study as ``(world, {"source": ..., "target": ...})`` and
``make_world(name)`` its world alone, for ``name`` in :data:`WORLD_NAMES`. Importing this
package registers the Gymnasium envs ``fconcepts/GridWorld-v0`` and ``fconcepts/Taxi-v0``.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from fconcepts.errors import require
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld
from fconcepts.worlds.gridworld import GridMap, GridRewards, gridworld_case, load_map
from fconcepts.worlds.gym_bridge import world_from_gymnasium
from fconcepts.worlds.gym_env import ENV_IDS, FiniteWorldEnv, register_envs
from fconcepts.worlds.taxi import taxi_case

__all__ = [
    "ENV_IDS", "WORLD_NAMES", "FiniteWorld", "FiniteWorldEnv", "GridMap", "GridRewards",
    "gridworld_case", "load_map", "make_case", "make_world", "register_envs", "taxi_case",
    "world_from_gymnasium",
]

_CASES: dict[str, Callable[..., tuple[FiniteWorld, dict[str, Perception]]]] = {
    "gridworld": gridworld_case,
    "taxi": taxi_case,
}
#: Names accepted by :func:`make_case` and :func:`make_world`.
WORLD_NAMES = tuple(_CASES)


def make_case(name: str, **kwargs: Any) -> tuple[FiniteWorld, dict[str, Perception]]:
    """A case study by name: ``"gridworld"`` (:func:`gridworld_case`) or ``"taxi"``
    (:func:`taxi_case`), with that function's keyword arguments.

    Returns
    -------
    world : FiniteWorld
    perceptions : dict of str to Perception
        ``{"source": ..., "target": ...}``.
    """
    require(name in _CASES, f"world must be one of {WORLD_NAMES}, got {name!r}")
    known = inspect.signature(_CASES[name]).parameters
    unknown = sorted(set(kwargs) - set(known))
    require(not unknown, f"world {name!r} takes no option {', '.join(unknown)}; its options "
                         f"are {', '.join(known)}")
    return _CASES[name](**kwargs)


def make_world(name: str, **kwargs: Any) -> FiniteWorld:
    """The world of :func:`make_case` alone."""
    return make_case(name, **kwargs)[0]


register_envs()
