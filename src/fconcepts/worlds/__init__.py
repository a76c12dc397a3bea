"""Worlds: finite MDPs stored as outcome tables, and the case studies built on them.

``make_case(name, **options)`` gives a case study of the registry (:mod:`fconcepts.cases`) as
``(world, {"source": ..., "target": ...})`` and ``make_world(name)`` its world alone; ``name``
is a built-in case (:data:`WORLD_NAMES`), an installed one, or ``module:name``. Importing
this package (like ``import fconcepts``) registers the cases' Gymnasium envs
(``fconcepts/GridWorld-v0``, ``fconcepts/Taxi-v0``).
"""

from __future__ import annotations

from typing import Any

from fconcepts import cases
from fconcepts.errors import InputError
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld
from fconcepts.worlds.gridworld import GridMap, GridRewards, gridworld_case, load_map
from fconcepts.worlds.gym_bridge import world_from_gymnasium
from fconcepts.worlds.gym_env import ENV_IDS, CaseEnv, FiniteWorldEnv, register_envs
from fconcepts.worlds.taxi import taxi_case

__all__ = [
    "ENV_IDS", "WORLD_NAMES", "CaseEnv", "FiniteWorld", "FiniteWorldEnv", "GridMap",
    "GridRewards", "gridworld_case", "load_map", "make_case", "make_world", "register_envs",
    "taxi_case", "world_from_gymnasium",
]

#: The built-in cases (:func:`fconcepts.cases.builtin_names`); :func:`make_case` also takes
#: installed ones and ``module:name``.
WORLD_NAMES = cases.builtin_names()


def make_case(name: str | cases.Case, **options: Any
              ) -> tuple[FiniteWorld, dict[str, Perception]]:
    """A case study by name (:func:`fconcepts.cases.get`), with its world options.

    Parameters
    ----------
    name : str or Case
        ``"gridworld"``, ``"taxi"``, an installed case, or ``module:name``.
    **options
        The case's world options by option name (``map``, ``noise``, ``rewards``) or by
        ``build`` parameter (``map_path``); the others keep the case's defaults.

    Returns
    -------
    world : FiniteWorld
    perceptions : dict of str to Perception
        ``{"source": ..., "target": ...}``.
    """
    try:
        case = cases.get(name)
    except InputError:
        if isinstance(name, str) and ":" not in name:
            raise InputError(f"world must be one of {', '.join(cases.names())}, or your own "
                             f"case as module:name; got {name!r}") from None
        raise  # module:name: the registry's message says what is missing
    return case.make(**options)


def make_world(name: str | cases.Case, **options: Any) -> FiniteWorld:
    """The world of :func:`make_case` alone."""
    return make_case(name, **options)[0]


register_envs()
