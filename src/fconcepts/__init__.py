"""fconcepts: hierarchical functional concepts for knowledge transfer among RL agents.

The reference implementation of Mousavi, Nili Ahmadabadi, Vosoughpour, Araabi and Zaare,
"Hierarchical functional concepts for knowledge transfer among reinforcement learning agents",
Iranian Journal of Fuzzy Systems 12(5), 2015. See ``SPEC.md`` for how the paper is read.
"""

from fconcepts._version import __version__

__all__ = ["__version__"]
