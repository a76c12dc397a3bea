"""Concept files: a hierarchy as JSON, saved atomically and loaded with full validation.

The format (version 1), which other tools read::

    {"format": "fconcepts.hierarchy", "version": 1, "n_actions": m,
     "thresholds": [eps_1, ...], "metadata": {...},
     "levels": [{"level": 1, "eps": 0.3,
                 "concepts": [{"id": 0, "center_q": [...], "center_u": [...],
                               "action_values": [...], "children": [...], "states": [...],
                               "weight": n}, ...]}, ...]}

- ``center_q``, ``center_u``, ``action_values``: ``n_actions`` finite numbers (``center_u >= 0``),
  ``<Q_FC, U_FC>`` of eq. 11-12 and the values a target acts on (SPEC 6);
- ``children``: at level 1, the row indices of the clustered input (state ids for a Q-table);
  above, concept ids of the level below; increasing. ``states``: the input rows covered,
  increasing (at level 1 equal to ``children``);
- ``weight``: the number of states covered, ``len(states)``, when every point has weight 1
  (``metadata.point_weights == "unit"``, always for a Q-table); with given point weights
  (``"given"``), the sum of the covered points' weights. A concept's weight is always the sum
  of its children's;
- ``metadata``: the parameters used and ``fconcepts_version``.

Floats are written with ``repr``, so a round trip is exact. Each level's concepts partition the
level below and the states; loading checks all of this and reports the first problem with the
file's name and the field's path.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from fconcepts.errors import InputError
from fconcepts.hierarchy import Concept, Hierarchy, Level
from fconcepts.io import atomic_write_text

FORMAT = "fconcepts.hierarchy"
VERSION = 1
_CONCEPT_KEYS = ("id", "center_q", "center_u", "action_values", "children", "states", "weight")
_WEIGHT_RTOL = 1e-9

__all__ = ["FORMAT", "VERSION", "from_dict", "load", "load_hierarchy", "save", "save_hierarchy",
           "to_dict"]


def _finite(x: int | float) -> bool:
    """Whether a JSON number is finite as a float (an integer beyond 1.8e308 is not)."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _short(x: Any, limit: int = 60) -> str:
    """``repr(x)`` cut to ``limit`` characters, for error messages about huge values."""
    text = repr(x)
    return text if len(text) <= limit else text[:limit] + "..."


def _number(x: float) -> int | float:
    """A weight as JSON: an integer when it is one (the usual count of states)."""
    return int(x) if float(x).is_integer() and abs(x) < 2**53 else float(x)


def _concept_dict(c: Concept) -> dict[str, Any]:
    return {"id": int(c.id), "center_q": [float(v) for v in c.center_q],
            "center_u": [float(v) for v in c.center_u],
            "action_values": [float(v) for v in c.action_values],
            "children": [int(v) for v in c.children], "states": [int(v) for v in c.states],
            "weight": _number(c.weight)}


def to_dict(hierarchy: Hierarchy, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
    """The hierarchy as the JSON-ready dict of the version-1 format.

    ``metadata`` entries are added to (and override) ``hierarchy.metadata`` in the result.
    """
    return {
        "format": FORMAT, "version": VERSION, "n_actions": hierarchy.n_actions,
        "thresholds": [float(t) for t in hierarchy.thresholds],
        "metadata": {**hierarchy.metadata, **(metadata or {})},
        "levels": [{"level": lev.level, "eps": float(lev.eps),
                    "concepts": [_concept_dict(c) for c in lev.concepts]}
                   for lev in hierarchy.levels],
    }


def _dumps(d: dict[str, Any]) -> str:
    """JSON text with one concept per line (valid JSON, readable, diff-friendly)."""
    def enc(x: Any) -> str:
        return json.dumps(x, allow_nan=False, separators=(", ", ": "))

    head = ",\n".join(f' "{k}": {enc(d[k])}' for k in d if k != "levels")
    levels = []
    for lev in d["levels"]:
        concepts = ",\n".join(f"    {enc(c)}" for c in lev["concepts"])
        levels.append(f'  {{"level": {lev["level"]}, "eps": {enc(lev["eps"])}, "concepts": [\n'
                      f"{concepts}\n  ]}}")
    return "{\n" + head + ',\n "levels": [\n' + ",\n".join(levels) + "\n ]\n}\n"


def save(hierarchy: Hierarchy, path: str | os.PathLike, *,
         metadata: dict[str, Any] | None = None) -> Path:
    """Write the hierarchy to ``path`` as JSON, atomically (temporary file, then ``os.replace``).

    Parameters
    ----------
    hierarchy : Hierarchy
        What to save; ``hierarchy.metadata`` must be JSON-serialisable.
    path : str or path-like
        Destination; its folder must exist.
    metadata : dict, optional
        Extra JSON-serialisable entries for the file's ``metadata`` (e.g. the experiment);
        ``hierarchy`` itself is not changed.

    Returns
    -------
    Path
        The path written.
    """
    out = Path(path)
    if not out.parent.is_dir():
        what = "is a file, not a folder" if out.parent.exists() else "does not exist"
        raise InputError(f"{out}: folder {out.parent} {what}; choose an existing folder or "
                         "create it first")
    if out.is_dir():
        raise InputError(f"{out}: is a folder; give a file name such as {out / 'H.json'}")
    try:
        text = _dumps(to_dict(hierarchy, metadata))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{out}: hierarchy cannot be written as JSON: {exc}") from exc
    try:
        atomic_write_text(out, text)
    except OSError as exc:
        raise InputError(f"{out}: cannot write the concept file ({exc.strerror or exc}); "
                         "choose a writable folder (--out)") from None
    return out


class _Checker:
    """Validation helpers that prefix every message with the source's name."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, problem: str) -> None:
        raise InputError(f"{self.source}: {where}: {problem}")

    def get(self, d: Any, key: str, where: str) -> Any:
        if not isinstance(d, dict):
            self.fail(where, f"must be a JSON object, got {type(d).__name__}")
        if key not in d:
            self.fail(where, f"missing field {key!r}")
        return d[key]

    def integer(self, x: Any, where: str, *, low: int = 0) -> int:
        if type(x) is not int or x < low:
            self.fail(where, f"must be an integer >= {low}, got {_short(x)}")
        return x

    def positive(self, x: Any, where: str) -> float:
        if type(x) not in (int, float) or not _finite(x) or x <= 0:
            self.fail(where, f"must be a positive finite number, got {_short(x)}")
        return float(x)

    def vector(self, x: Any, m: int, where: str, *, nonneg: bool = False) -> np.ndarray:
        if not isinstance(x, list) or len(x) != m:
            got = f"{len(x)} entries" if isinstance(x, list) else type(x).__name__
            self.fail(where, f"must be a list of n_actions = {_short(m)} numbers, got {got}")
        if not all(type(v) in (int, float) for v in x):
            self.fail(where, "must hold numbers only")
        if not all(_finite(v) for v in x):  # also integers beyond the float range
            self.fail(where, "must be finite (no NaN or infinity)")
        arr = np.array(x, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            self.fail(where, "must be finite (no NaN or infinity)")
        if nonneg and np.any(arr < 0):
            self.fail(where, f"must be >= 0 (an uncertainty), got {x}")
        return arr

    def ids(self, x: Any, where: str) -> np.ndarray:
        if not isinstance(x, list) or not x:
            self.fail(where, "must be a non-empty list of integers")
        if not all(type(v) is int and 0 <= v < 2**63 for v in x):
            self.fail(where, "must hold non-negative integers (below 2**63) only")
        arr = np.array(x, dtype=np.int64)
        if np.any(np.diff(arr) <= 0):
            self.fail(where, "must be strictly increasing (sorted, no duplicates)")
        return arr


def _concepts(ck: _Checker, raw: Any, m: int, where: str) -> list[Concept]:
    if not isinstance(raw, list) or not raw:
        ck.fail(where, "must be a non-empty list of concepts")
    out = []
    for j, c in enumerate(raw):
        w = f"{where}[{j}]"
        for key in _CONCEPT_KEYS:
            ck.get(c, key, w)
        if ck.integer(c["id"], f"{w}.id") != j:
            ck.fail(f"{w}.id", f"must equal its position {j}, got {_short(c['id'])}")
        out.append(Concept(
            id=j, center_q=ck.vector(c["center_q"], m, f"{w}.center_q"),
            center_u=ck.vector(c["center_u"], m, f"{w}.center_u", nonneg=True),
            action_values=ck.vector(c["action_values"], m, f"{w}.action_values"),
            children=ck.ids(c["children"], f"{w}.children"),
            states=ck.ids(c["states"], f"{w}.states"),
            weight=ck.positive(c["weight"], f"{w}.weight")))
    return out


def _check_links(ck: _Checker, concepts: list[Concept], below: list[Concept] | None,
                 where: str, unit: bool) -> None:
    """Children and states of one level consistent with the level below (a partition)."""
    if below is None:
        seen: set[int] = set()
        for c in concepts:
            w = f"{where}[{c.id}]"
            if not np.array_equal(c.children, c.states):
                ck.fail(w, "at level 1 children and states must be the same input rows")
            if seen.intersection(c.states.tolist()):
                ck.fail(f"{w}.states", "shares input rows with another concept of level 1")
            seen.update(c.states.tolist())
            if unit and c.weight != len(c.states):
                ck.fail(f"{w}.weight", f"must equal the number of states, {len(c.states)}, "
                                       f"with unit point weights; got {c.weight!r}")
        return
    owner = np.full(len(below), -1, dtype=np.int64)
    for c in concepts:
        w = f"{where}[{c.id}]"
        if c.children[-1] >= len(below):
            ck.fail(f"{w}.children", f"refers to concept {int(c.children[-1])}, but the level "
                                     f"below has {len(below)}")
        clash = owner[c.children] >= 0
        if clash.any():
            ck.fail(f"{w}.children", f"concept {int(c.children[clash][0])} of the level below "
                                     "already belongs to another concept")
        owner[c.children] = c.id
        states = np.sort(np.concatenate([below[i].states for i in c.children]))
        if not np.array_equal(states, c.states):
            ck.fail(f"{w}.states", "must be the union of its children's states")
        total = sum(below[i].weight for i in c.children)
        if not math.isfinite(total):
            ck.fail(f"{w}.weight", "the sum of its children's weights overflows; rescale the "
                                   "point weights")
        if abs(c.weight - total) > _WEIGHT_RTOL * total:
            ck.fail(f"{w}.weight", f"must be the sum of its children's weights, {total!r}; got "
                                   f"{c.weight!r}")
    if (owner < 0).any():
        ck.fail(where, f"concept {int(np.flatnonzero(owner < 0)[0])} of the level below is no "
                       "concept's child (children must partition the level below)")


def from_dict(d: Any, source: str = "<dict>") -> Hierarchy:
    """A :class:`Hierarchy` from a parsed version-1 document, validated.

    Parameters
    ----------
    d : dict
        The parsed JSON.
    source : str
        Name used in error messages (the file).

    Raises
    ------
    InputError
        Naming the source, the field and the problem.
    """
    ck = _Checker(source)
    fmt = ck.get(d, "format", "top level")
    if fmt != FORMAT:
        ck.fail("format", f"is {fmt!r}: not an fconcepts hierarchy file (expected {FORMAT!r})")
    version = ck.get(d, "version", "top level")
    if version != VERSION or type(version) is not int:
        ck.fail("version", f"is {version!r}; this fconcepts reads version {VERSION}")
    m = ck.integer(ck.get(d, "n_actions", "top level"), "n_actions", low=1)
    raw_t = ck.get(d, "thresholds", "top level")
    if not isinstance(raw_t, list) or not raw_t:
        ck.fail("thresholds", "must be a non-empty list of numbers")
    thresholds = [ck.positive(t, f"thresholds[{i}]") for i, t in enumerate(raw_t)]
    if any(b <= a for a, b in zip(thresholds, thresholds[1:], strict=False)):
        ck.fail("thresholds", "must be strictly increasing")
    metadata = ck.get(d, "metadata", "top level")
    if not isinstance(metadata, dict):
        ck.fail("metadata", "must be a JSON object")
    unit = metadata.get("point_weights", "unit") == "unit"
    raw_levels = ck.get(d, "levels", "top level")
    if not isinstance(raw_levels, list) or not raw_levels:
        ck.fail("levels", "must be a non-empty list")
    levels: list[Level] = []
    below: list[Concept] | None = None
    for i, lev in enumerate(raw_levels):
        where = f"levels[{i}]"
        if ck.integer(ck.get(lev, "level", where), f"{where}.level") != i + 1:
            ck.fail(f"{where}.level", f"must be {i + 1} (levels are numbered 1..H in order)")
        eps = ck.positive(ck.get(lev, "eps", where), f"{where}.eps")
        if eps not in thresholds:
            ck.fail(f"{where}.eps", f"{eps!r} is not one of the thresholds {thresholds}")
        if levels and eps <= levels[-1].eps:
            ck.fail(f"{where}.eps", "must be above the eps of the level below")
        concepts = _concepts(ck, ck.get(lev, "concepts", where), m, f"{where}.concepts")
        _check_links(ck, concepts, below, f"{where}.concepts", unit)
        levels.append(Level(level=i + 1, eps=eps, concepts=tuple(concepts)))
        below = concepts
    return Hierarchy(levels, n_actions=m, thresholds=thresholds, metadata=metadata)


def _reject_constant(name: str) -> None:
    raise ValueError(f"{name} is not allowed (values must be finite)")


def load(path: str | os.PathLike) -> Hierarchy:
    """Read and validate a concept file.

    Parameters
    ----------
    path : str or path-like
        A version-1 ``fconcepts.hierarchy`` JSON file.

    Returns
    -------
    Hierarchy

    Raises
    ------
    InputError
        If the file is missing, not UTF-8 JSON (truncated, corrupt), holds NaN or infinity, or
        breaks the format; the message names the file and the field.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a folder, expected a concept file (.json)") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text file (not UTF-8); expected concept JSON") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read: {exc.strerror}") from None
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: not valid JSON (truncated or corrupt?): {exc.msg} at line "
                         f"{exc.lineno} column {exc.colno}") from None
    except ValueError as exc:
        raise InputError(f"{p}: {exc}") from None
    except RecursionError:
        raise InputError(f"{p}: JSON nested too deeply; not a concept file (corrupt?)") from None
    return from_dict(doc, str(p))


save_hierarchy = save
load_hierarchy = load
