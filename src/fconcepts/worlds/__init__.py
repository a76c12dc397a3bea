"""Worlds: finite MDPs stored as outcome tables, and the paper's case studies."""

from fconcepts.worlds.base import FiniteWorld

__all__ = ["FiniteWorld"]
