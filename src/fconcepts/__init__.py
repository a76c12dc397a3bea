"""fconcepts: hierarchical functional concepts for knowledge transfer among RL agents.

The reference implementation of Mousavi, Nili Ahmadabadi, Vosoughpour, Araabi and Zaare,
"Hierarchical functional concepts for knowledge transfer among reinforcement learning agents",
Iranian Journal of Fuzzy Systems 12(5), 2015. See ``SPEC.md`` for how the paper is read.

Importing the package registers the built-in cases' Gymnasium envs (``fconcepts/GridWorld-v0``,
``fconcepts/Taxi-v0``), as Gymnasium 1.x expects of a package of envs: ``import fconcepts;
gymnasium.make("fconcepts/Taxi-v0")``. The registration uses string entry points
(:data:`fconcepts.cases.BUILTIN_ENVS`), so the import stays quick: no world is built and
neither numba, matplotlib nor scipy is imported.
"""

from fconcepts import cases as _cases
from fconcepts._version import __version__

__all__ = ["__version__"]

_cases.register_envs()
