"""``fconcepts sweep``: a grid of protocols written in a TOML file, run as cells keyed by their
content, on this machine's processes or on a Ray cluster, resumable.

A sweep file (read with :mod:`tomllib`): a scalar is fixed, a list is swept (every
combination). Top-level keys apply to every case (``case`` lists the cases, ``conditions``
the one paired set of conditions every setting runs); a table named after a case holds that
case's own keys; the table ``[sweep]`` holds the sweep's own settings (:data:`SETTINGS`). Any
field of :class:`~fconcepts.experiments.ProtocolConfig`,
:class:`~fconcepts.learning.LearnerConfig` or :class:`~fconcepts.conditions_base.ConditionParams`,
and any world option of the cases, is a key by its field's name. A list-valued parameter
(``thresholds``) is fixed as a list and swept as a list of lists. ``docs/sweeps.md`` says more.

Each *setting* (one combination) is one protocol. Its work is cut into *cells*: one condition
on a block of runs, each keyed by a digest of everything that determines its result (the
protocol without its run count and condition list, input files by their contents, the
condition, the runs, the code digest and the versions:
:func:`~fconcepts.sweep_cells.cell_key`). Seeds are the protocol's (:mod:`fconcepts.seeding`),
never the order of execution. A *source* is trained and clustered once per distinct source
(:func:`~fconcepts.sweep_cells.source_key`) and shared by every cell that uses it. Both are
tasks on the backends of :mod:`fconcepts.backends`; the driver writes each result atomically
(``cells/<key>.npz``, ``sources/<key>.pkl``) as it arrives, so a rerun computes only what is
missing, whatever stopped the last one.

This module reads the sweep file (:func:`load_sweep`, :func:`parse_sweep`: a :class:`Sweep`,
its settings each a :class:`Setting`); :mod:`fconcepts.sweep_cells` keys its cells and
sources and holds their tasks; :mod:`fconcepts.sweep_run` is the driver
(:func:`~fconcepts.sweep_run.run_sweep`) and reads the stored cells back;
:mod:`fconcepts.sweep_report` reduces them.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fconcepts import cases, provenance
from fconcepts.conditions import CONDITIONS
from fconcepts.conditions_base import ConditionParams
from fconcepts.errors import InputError, require
from fconcepts.experiments import ProtocolConfig
from fconcepts.learning import LearnerConfig
from fconcepts.sweep_cells import digest

#: The sweep's own settings (table ``[sweep]``): name -> (type, default, help).
SETTINGS: dict[str, tuple[type, Any, str]] = {
    "resamples": (int, 1000, "bootstrap resamples per interval of metrics.csv"),
    "block_runs": (int, 0, "runs per cell (0: enough for about 5,000 episodes a cell, so that "
                           "a task is well over 100 ms of work)"),
    "figures": (bool, True, "draw the figures of each metric against each swept parameter"),
}
#: Keys that are not swept even when lists (one paired set of conditions per setting).
FIXED_LISTS = ("conditions",)
_CONFIG_CLASSES = (ProtocolConfig, LearnerConfig, ConditionParams)
_NOT_KEYS = {"case", "learner", "condition_params", "options", "conditions"}


# ---- the sweep file -------------------------------------------------------------------------

@dataclass(frozen=True)
class Setting:
    """One combination of a sweep: its case, its swept values (the columns of metrics.csv)
    and its protocol."""

    case: str
    swept: dict[str, Any]
    config: ProtocolConfig


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file: its settings in file order, the swept keys (``case`` first) and
    the sweep's own settings."""

    settings: list[Setting]
    swept_keys: tuple[str, ...]
    options: dict[str, Any]
    text: str = ""


def _field_types() -> dict[str, tuple[Any, tuple | None, str]]:
    """Every parameter key: name -> (type hint, choices, owner class name)."""
    out: dict[str, tuple[Any, tuple | None, str]] = {}
    for cls in _CONFIG_CLASSES:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name not in _NOT_KEYS:
                out[f.name] = (hints[f.name], f.metadata.get("choices"), cls.__name__)
    return out


def _base_type(hint: Any) -> Any:
    """``X`` of ``X | None``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return next(a for a in typing.get_args(hint) if a is not type(None))
    return hint


def _is_list_param(hint: Any) -> bool:
    return typing.get_origin(_base_type(hint)) is tuple


def _check_scalar(key: str, value: Any, kind: Any, where: str) -> Any:
    """``value`` as ``kind`` (int, float, str, bool), or an error naming ``key``."""
    names = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}
    ok = (isinstance(value, bool) if kind is bool else
          isinstance(value, int) and not isinstance(value, bool) if kind is int else
          isinstance(value, int | float) and not isinstance(value, bool) if kind is float else
          isinstance(value, str))
    require(ok, f"sweep file: {where}{key} must be {names.get(kind, kind)}, got "
                f"{type(value).__name__} {value!r}")
    if kind is float:
        require(math.isfinite(value), f"sweep file: {where}{key} must be finite, got {value!r}")
        return float(value)
    return value


def _values(key: str, value: Any, hint: Any, choices: tuple | None, where: str
            ) -> tuple[list[Any], bool]:
    """The values of ``key`` (checked) and whether it is swept."""
    base = _base_type(hint)
    if _is_list_param(hint):  # a list is one value; a list of lists is swept
        item = typing.get_args(base)[0]
        require(isinstance(value, list), f"sweep file: {where}{key} must be a list (or a list "
                                         f"of lists to sweep it), got {value!r}")
        require(len(value) > 0, f"sweep file: {where}{key} is an empty list; give at least "
                                "one value")
        swept = all(isinstance(v, list) for v in value)
        out = []
        for one in (value if swept else [value]):
            require(isinstance(one, list) and len(one) > 0,
                    f"sweep file: {where}{key}: mix no lists with values; give a list, or a "
                    "list of non-empty lists to sweep it")
            out.append(tuple(_check_scalar(key, v, item, where) for v in one))
        return out, swept
    swept = isinstance(value, list)
    items = value if swept else [value]
    require(len(items) > 0, f"sweep file: {where}{key} is an empty list; give at least one "
                            "value")
    out = [_check_scalar(key, v, base, where) for v in items]
    if choices is not None:
        bad = [v for v in out if v not in choices]
        if bad:
            raise InputError(f"sweep file: {where}{key} must be one of "
                             f"{', '.join(map(str, choices))}, got {bad[0]!r}")
    return out, swept


def _option_values(key: str, value: Any, spec: cases.CaseOption, where: str
                   ) -> tuple[list[Any], bool]:
    kind = {"float": float, "int": int, "bool": bool}.get(spec.kind, str)
    return _values(key, value, kind, spec.choices, where)


def _case_names(value: Any) -> list[str]:
    require(value is not None, "sweep file: no key case; name the case studies, e.g. "
                               "case = [\"gridworld\", \"taxi\"]")
    names, _ = _values("case", value, str, None, "")
    for name in names:
        require(":" in name or name in cases.names(),
                f"sweep file: case {name!r} is unknown; choose from {', '.join(cases.names())} "
                "or name your own as module:name")
        cases.get(name)  # a module:name case is loaded here (its errors name it)
    require(len(set(names)) == len(names), f"sweep file: case repeats: {names}")
    return names


def _conditions(value: Any) -> tuple[str, ...]:
    require(isinstance(value, list) and all(isinstance(v, str) for v in value),
            f"sweep file: conditions must be a list of condition names, got {value!r}")
    require(len(value) > 0, "sweep file: conditions is an empty list; give at least one, "
                            "e.g. [\"none\", \"hierarchy\"]")
    bad = [c for c in value if c not in CONDITIONS]
    if bad:
        raise InputError(f"sweep file: conditions: unknown condition {bad[0]!r}; choose from "
                         f"{', '.join(CONDITIONS)}")
    require(len(set(value)) == len(value), f"sweep file: conditions repeat: {value}")
    return tuple(value)


def _case_params(case: str, top: dict[str, Any], own: dict[str, Any], names: list[str]
                 ) -> list[tuple[str, list[Any], bool]]:
    """The checked (key, values, swept) of one case: the top-level keys, then its table's
    (which replace a top-level key of the same name)."""
    spec = cases.get(case)
    types_ = _field_types()
    merged = {**top, **own}
    out = []
    for key, value in merged.items():
        where = f"[{case}] " if key in own else ""
        if key in spec.options:
            vals, swept = _option_values(key, value, spec.options[key], where)
        elif key in types_:
            hint, choices, _ = types_[key]
            vals, swept = _values(key, value, hint, choices, where)
        elif key in ("case", "conditions"):
            raise InputError(f"sweep file: [{case}] {key}: set {key} once, at the top level "
                             "(one paired set of conditions for every setting)")
        elif key in top and (taker := _taker(key, names)) is not None:
            raise InputError(f"sweep file: top-level key {key} is an option case {case!r} lacks "
                             f"(its options: {', '.join(spec.options) or 'none'}); move it into "
                             f"the table of the cases that take it, e.g. [{taker}]")
        else:
            raise InputError(f"sweep file: {where}unknown key {key}; a key is a protocol, "
                             f"learner or condition parameter by its field's name, or an "
                             f"option of case {case!r} ({', '.join(spec.options) or 'none'})")
        out.append((key, vals, swept))
    return out


def _taker(key: str, names: list[str]) -> str | None:
    """A case that takes the option ``key`` (those of the sweep first), or None."""
    return next((c for c in dict.fromkeys([*names, *cases.names()])
                 if key in cases.get(c).options), None)


def parse_sweep(text: str, name: str = "sweep file") -> Sweep:
    """Parse and check a sweep file's text and expand its grid; every error is an
    :class:`InputError` naming the key, raised before any work."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{name} is not valid TOML: {exc}") from None
    names = _case_names(doc.get("case"))
    conditions = _conditions(doc.get("conditions", ["none", "hierarchy"]))
    options = _sweep_options(doc.get("sweep", {}))
    tables = {k: v for k, v in doc.items() if isinstance(v, dict) and k != "sweep"}
    for key in tables:
        require(key in names, f"sweep file: table [{key}] names no case of the sweep's case "
                              f"({', '.join(names)}); "
                              + ("add it to case" if key in cases.names() or ":" in key
                                 else "a table holds one case's own keys"))
    top = {k: v for k, v in doc.items() if k not in ("case", "conditions", "sweep")
           and k not in tables}
    settings: list[Setting] = []
    swept_keys: dict[str, None] = {"case": None}
    worlds: set[str] = set()  # each distinct world built once here: bad options fail now
    for case in names:
        params = _case_params(case, top, tables.get(case, {}), names)
        for key, _, swept in params:
            if swept:
                swept_keys[key] = None
        keys = [p[0] for p in params]
        for combo in itertools.product(*(p[1] for p in params)):
            values = dict(zip(keys, combo, strict=True))
            swept = {"case": case, **{k: v for (k, _, s), v in zip(params, combo, strict=True)
                                      if s}}
            cfg = _config(case, values, conditions)
            _check_world(cfg, values, worlds)
            settings.append(Setting(case, swept, cfg))
    return Sweep(settings, tuple(swept_keys), options, text)


def _sweep_options(table: Any) -> dict[str, Any]:
    require(isinstance(table, dict), "sweep file: sweep must be a table [sweep] of the sweep's "
                                     f"settings ({', '.join(SETTINGS)})")
    out = {k: default for k, (_, default, _) in SETTINGS.items()}
    for key, value in table.items():
        require(key in SETTINGS, f"sweep file: [sweep] unknown key {key}; its keys are "
                                 f"{', '.join(SETTINGS)}")
        out[key] = _check_scalar(key, value, SETTINGS[key][0], "[sweep] ")
    require(out["resamples"] >= 1, "sweep file: [sweep] resamples must be at least 1")
    require(out["block_runs"] >= 0, "sweep file: [sweep] block_runs must be at least 0")
    return out


def _config(case: str, values: dict[str, Any], conditions: tuple[str, ...]) -> ProtocolConfig:
    """The protocol of one setting (its checks name the field)."""
    spec = cases.get(case)
    by: dict[str, dict[str, Any]] = {c.__name__: {} for c in _CONFIG_CLASSES}
    options: dict[str, Any] = {}
    types_ = _field_types()
    for key, v in values.items():
        if key in spec.options:
            options[key] = v
        else:
            by[types_[key][2]][key] = v
    learner = dataclasses.replace(spec.learner or LearnerConfig(), **by["LearnerConfig"])
    try:
        return ProtocolConfig(case=case, conditions=conditions, options=options,
                              learner=learner,
                              condition_params=ConditionParams(**by["ConditionParams"]),
                              **by["ProtocolConfig"])
    except InputError as exc:
        where = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        raise InputError(f"sweep file: case {case!r} ({where}): {exc}") from None


def _check_world(cfg: ProtocolConfig, values: dict[str, Any], seen: set[str]) -> None:
    """Build the world of ``cfg`` once per distinct world (its options' errors name the
    setting), and read its input files."""
    key = digest([cfg.case, cfg.to_dict().get("map"), {k: cfg.options[k] for k in cfg.options}])
    if key in seen:
        return
    try:
        cfg.spec.make(**cfg.options)
        provenance.input_digests(cfg)
    except InputError as exc:
        where = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        raise InputError(f"sweep file: case {cfg.case!r} ({where}): {exc}") from None
    seen.add(key)


def load_sweep(path: str | Path) -> Sweep:
    """:func:`parse_sweep` of a file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"sweep file {p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"sweep file {p}: cannot be read ({exc})") from None
    return parse_sweep(text, f"sweep file {p}")
