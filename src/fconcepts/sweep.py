"""``fconcepts sweep``: a grid of protocols written in a TOML file, run as cells keyed by their
content, on this machine's processes or on a Ray cluster, resumable.

A sweep file (read with :mod:`tomllib`): a scalar is fixed, a list is swept (every
combination). Top-level keys apply to every case (``case`` lists the cases, ``conditions``
the one paired set of conditions every setting runs); a table named after a case holds that
case's own keys; the table ``[sweep]`` holds the sweep's own settings (:data:`SETTINGS`). Any
field of :class:`~fconcepts.experiments.ProtocolConfig`,
:class:`~fconcepts.learning.LearnerConfig` or :class:`~fconcepts.conditions.ConditionParams`,
and any world option of the cases, is a key by its field's name. A list-valued parameter
(``thresholds``) is fixed as a list and swept as a list of lists. ``docs/sweeps.md`` says more.

Each *setting* (one combination) is one protocol. Its work is cut into *cells*: one condition
on a block of runs, each keyed by a digest of everything that determines its result (the
protocol without its run count and condition list, input files by their contents, the
condition, the runs, the code digest and the versions: :func:`cell_key`). Seeds are the
protocol's (:mod:`fconcepts.seeding`), never the order of execution. A *source* is trained and
clustered once per distinct source (:func:`source_key`) and shared by every cell that uses
it. Both are tasks on the backends of :mod:`fconcepts.backends`; the driver writes each result
atomically (``cells/<key>.npz``, ``sources/<key>.pkl``) as it arrives, so a rerun computes only
what is missing, whatever stopped the last one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import logging
import math
import pickle
import signal
import sys
import time
import tomllib
import types
import typing
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from fconcepts import cases, provenance
from fconcepts.backends import Task, make_backend
from fconcepts.conditions import CONDITIONS, ConditionParams
from fconcepts.errors import InputError, require
from fconcepts.experiments import (
    RUN_FIELDS,
    ProtocolConfig,
    Source,
    case_context,
    make_case,
    optimal_actions,
    run_one,
    train_source,
)
from fconcepts.io import atomic_savez, atomic_write, atomic_write_json, remove_stale_temporaries
from fconcepts.learning import LearnerConfig
from fconcepts.runner import _on_sigterm

log = logging.getLogger(__name__)

#: The sweep's own settings (table ``[sweep]``): name -> (type, default, help).
SETTINGS: dict[str, tuple[type, Any, str]] = {
    "resamples": (int, 1000, "bootstrap resamples per interval of metrics.csv"),
    "block_runs": (int, 0, "runs per cell (0: enough for about 5,000 episodes a cell, so that "
                           "a task is well over 100 ms of work)"),
    "figures": (bool, True, "draw the figures of each metric against each swept parameter"),
}
#: Episodes a cell holds at least by default (``block_runs = 0``): about 0.2 s of work.
BLOCK_EPISODES = 5000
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


# ---- keys -----------------------------------------------------------------------------------

def digest(obj: Any) -> str:
    """SHA-256 of the canonical JSON of ``obj`` (keys sorted: independent of dict order)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _provenance(cfg: ProtocolConfig) -> dict[str, Any]:
    """The protocol as a key: its parameters with every input file replaced by the digest of
    its contents, and the code, versions and user case code that produce it."""
    d = cfg.to_dict()
    for name, sha in provenance.input_digests(cfg).items():
        d[name] = {"sha256": sha}
    return {"protocol": d, "code": provenance.code_digest(), "versions": provenance.versions(),
            "case_code": provenance.case_code(cfg.spec)}


#: The protocol's fields that the source's training and clustering read (train_source).
SOURCE_FIELDS = ("case", "learner", "source_episodes", "thresholds", "algorithm", "order",
                 "action_values", "concept_uncertainty", "concepts")


def source_key(cfg: ProtocolConfig) -> str:
    """The digest of everything that determines the source of ``cfg``: its world, learner,
    training length, clustering, seeds (as resolved), code and versions."""
    p = _provenance(cfg)
    d = p.pop("protocol")
    world = {k: d[k] for k in cfg.options}
    seq = cfg.seeds.source()
    return digest({"kind": "source", **p, **{k: d[k] for k in SOURCE_FIELDS}, "world": world,
                   "source_seed": [seq.entropy, list(seq.spawn_key)],
                   "order_seed": cfg.seeds.order()})


def cell_key(cfg: ProtocolConfig, condition: str, runs: tuple[int, ...],
             content: dict[str, Any] | None = None) -> str:
    """The digest of everything that determines one cell's result: the protocol without its
    run count and its list of conditions (run k depends on neither), its input files by
    content, the condition, the runs, the code and the versions (``content``: that of
    :func:`cell_content`, computed once per protocol)."""
    content = cell_content(cfg) if content is None else content
    return digest({"kind": "cell", **content, "condition": condition, "runs": list(runs)})


def cell_content(cfg: ProtocolConfig) -> dict[str, Any]:
    """What every cell key of ``cfg`` holds besides its condition and runs."""
    p = _provenance(cfg)
    for name in ("runs", "conditions"):
        p["protocol"].pop(name)
    return p


def blocks(cfg: ProtocolConfig, block_runs: int = 0) -> list[tuple[int, ...]]:
    """The runs ``0 .. runs - 1`` in blocks of ``block_runs`` (0: :data:`BLOCK_EPISODES`
    episodes a block); from the content only, never from the number of workers."""
    size = block_runs or max(1, math.ceil(BLOCK_EPISODES / cfg.episodes))
    return [tuple(range(i, min(i + size, cfg.runs))) for i in range(0, cfg.runs, size)]


@dataclass(frozen=True)
class Cell:
    """One condition of one setting on a block of runs, and where its result goes."""

    key: str
    setting: int
    condition: str
    runs: tuple[int, ...]
    source: str


def plan(sweep: Sweep) -> tuple[list[Cell], dict[str, ProtocolConfig]]:
    """Every cell of the sweep (setting by setting), and one protocol per distinct source."""
    cells, sources = [], {}
    block = sweep.options["block_runs"]
    for i, s in enumerate(sweep.settings):
        skey = source_key(s.config)
        sources.setdefault(skey, s.config)
        content = cell_content(s.config)
        for runs in blocks(s.config, block):
            for c in s.config.conditions:
                cells.append(Cell(cell_key(s.config, c, runs, content), i, c, runs, skey))
    return cells, sources


# ---- the tasks (pure: content in, result out) -----------------------------------------------

def source_task(cfg: ProtocolConfig) -> Source:
    """Train and cluster the source of ``cfg`` (SPEC 7 step 1)."""
    world, perceptions = make_case(cfg)
    return train_source(cfg, world, perceptions)


_CONTEXTS: OrderedDict[str, tuple] = OrderedDict()  # per worker process: the last few cases


def _context(cfg: ProtocolConfig, skey: str, source: Source):
    key = digest([skey, cfg.to_dict()])
    if key not in _CONTEXTS:
        world, perceptions = make_case(cfg)
        optimal = optimal_actions(world, cfg.learner.gamma) if cfg.learner.gamma < 1 else None
        _CONTEXTS[key] = (case_context(cfg, world, perceptions, source), optimal)
        while len(_CONTEXTS) > 4:
            _CONTEXTS.popitem(last=False)
    _CONTEXTS.move_to_end(key)
    return _CONTEXTS[key]


def cell_task(cfg: ProtocolConfig, condition: str, runs: tuple[int, ...], skey: str,
              source: Source) -> dict[str, np.ndarray]:
    """Runs ``runs`` of ``condition`` (each from its own seed, :func:`run_one`): every field
    of :data:`~fconcepts.experiments.RUN_FIELDS`, stacked over the runs."""
    ctx, optimal = _context(cfg, skey, source)
    out = [run_one(cfg, ctx, cfg.seeds.run(k), optimal, (condition,)) for k in runs]
    return {f: np.stack([o[f"{condition}/{f}"] for o in out]) for f in RUN_FIELDS}


# ---- the driver -----------------------------------------------------------------------------

class Store:
    """A sweep's output folder: ``cells/<key>.npz``, ``sources/<key>.pkl`` (and ``.json``,
    what the reports read of a source), each written atomically."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.cells, self.sources = self.folder / "cells", self.folder / "sources"
        for d in (self.cells, self.sources):
            d.mkdir(parents=True, exist_ok=True)
            remove_stale_temporaries(d)

    def cell_path(self, key: str) -> Path:
        return self.cells / f"{key}.npz"

    def has_cell(self, key: str) -> bool:
        """Whether the cell ``key`` is stored whole (a damaged file is recomputed)."""
        if not self.cell_path(key).exists():
            return False
        try:
            with np.load(self.cell_path(key)) as z:
                return str(z["key"]) == key and set(RUN_FIELDS) <= set(z.files)
        except Exception as exc:
            log.warning("cell %s unreadable (%s); it will be recomputed", key, exc)
            return False

    def load_cell(self, key: str) -> dict[str, np.ndarray] | None:
        """The cell's arrays; None when absent, damaged or holding another key."""
        try:
            with np.load(self.cell_path(key)) as z:
                require(str(z["key"]) == key, "it holds another cell")
                return {f: z[f] for f in RUN_FIELDS}
        except Exception as exc:  # absent or damaged: recomputed, never trusted
            if self.cell_path(key).exists():
                log.warning("cell %s unreadable (%s); it will be recomputed", key, exc)
            return None

    def save_cell(self, cell: Cell, arrays: dict[str, np.ndarray]) -> None:
        atomic_savez(self.cell_path(cell.key), {**arrays, "key": np.array(cell.key)})

    def load_source(self, key: str) -> Source | None:
        try:
            with (self.sources / f"{key}.pkl").open("rb") as fh:
                return pickle.load(fh)
        except Exception:
            return None

    def source_summary(self, key: str) -> dict[str, Any] | None:
        try:
            return json.loads((self.sources / f"{key}.json").read_text())
        except (OSError, ValueError):
            return None

    def save_source(self, key: str, source: Source) -> None:
        atomic_write(self.sources / f"{key}.pkl", lambda fh: pickle.dump(source, fh), True)
        atomic_write_json(self.sources / f"{key}.json", summary_of(source))

    def clear(self) -> None:
        for d in (self.cells, self.sources):
            for p in d.iterdir():
                if p.is_file():
                    p.unlink()


def summary_of(source: Source) -> dict[str, Any]:
    """What the tables read of a source: its training steps, concepts per level, checks."""
    return {"steps": int(source.steps), "n_points": int(source.n_points),
            "concepts": [len(lv.concepts) for lv in source.hierarchy.levels],
            "greedy_success": float(source.greedy.success_rate)}


class SweepProgress:
    """Cells and runs done and time left: a bar on a terminal, plain lines otherwise."""

    def __init__(self, cells: int, runs: int, stream: TextIO | None = None,
                 done_cells: int = 0, done_runs: int = 0) -> None:
        self.cells, self.runs = cells, runs
        self.done_cells, self.done_runs, self.start = done_cells, done_runs, done_runs
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0, self._last = time.monotonic(), -1.0

    def update(self, runs: int) -> None:
        self.done_cells += 1
        self.done_runs += runs
        now, finished = time.monotonic(), self.done_cells >= self.cells
        if not finished and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        rate = (self.done_runs - self.start) / max(now - self.t0, 1e-9)
        left = (self.runs - self.done_runs) / rate if rate > 0 else float("nan")
        fill = int(30 * self.done_cells / max(self.cells, 1))
        text = (f"sweep [{'#' * fill}{'.' * (30 - fill)}] {self.done_cells}/{self.cells} cells, "
                f"{self.done_runs}/{self.runs} runs, {left:.1f} s left")
        self.stream.write(f"\r{text} " + ("\n" if finished else "") if self.tty else text + "\n")
        self.stream.flush()


@dataclass
class SweepRun:
    """What one invocation did: cells and sources computed now, and found on disk."""

    cells: list[Cell]
    computed_cells: int
    computed_sources: int
    seconds: float
    folder: Path


def run_sweep(sweep: Sweep, out: Path, backend: str = "processes", jobs: int = 1,
              address: str | None = None, overwrite: bool = False,
              stream: TextIO | None = None, reduce: bool = True) -> SweepRun:
    """Run every cell of ``sweep`` not yet in ``out`` on ``backend``, then (``reduce``) write
    ``metrics.csv``, ``summary.md`` and the figures."""
    t0 = time.perf_counter()
    out = Path(out)
    cells, source_cfgs = plan(sweep)  # the keys read every input file: errors before work
    executor = make_backend(backend, jobs, address)
    store = Store(out)
    if overwrite:
        store.clear()
    atomic_write_json(out / "sweep.json", {
        "format": "fconcepts.sweep", "version": 1, "file": sweep.text,
        "options": sweep.options, "swept": list(sweep.swept_keys),
        "settings": [{"swept": s.swept, "protocol": s.config.to_dict()}
                     for s in sweep.settings],
        "provenance": {"code": provenance.code_digest(), "versions": provenance.versions()},
        "command": " ".join(sys.argv)})
    # a cell shared by two settings (they differ only in the run count, say) runs once
    todo = list({c.key: c for c in cells if not store.has_cell(c.key)}.values())
    need = {c.source for c in todo}
    have = {k: s for k in need if (s := store.load_source(k)) is not None}
    tasks = [Task(("source", k), source_task, (source_cfgs[k],)) for k in sorted(need - set(have))]
    tasks += [Task(("cell", c.key), cell_task,
                   (sweep.settings[c.setting].config, c.condition, c.runs, c.source),
                   deps=(("source", c.source),)) for c in todo]
    unique = {c.key: c for c in cells}.values()
    total_runs, todo_runs = sum(len(c.runs) for c in unique), sum(len(c.runs) for c in todo)
    progress = SweepProgress(len(unique), total_runs, stream, len(unique) - len(todo),
                             total_runs - todo_runs)
    by_key = {c.key: c for c in todo}
    counts = {"cells": 0, "sources": 0}

    def done(task: Task, result: Any) -> None:
        kind, key = task.key
        if kind == "source":
            store.save_source(key, result)
            counts["sources"] += 1
        else:
            store.save_cell(by_key[key], result)
            counts["cells"] += 1
            progress.update(len(by_key[key].runs))

    if todo:
        old = signal.signal(signal.SIGTERM, _on_sigterm)  # saved cells stay; exit 143
        try:
            executor.run(tasks, done, {("source", k): s for k, s in have.items()})
        finally:
            signal.signal(signal.SIGTERM, old)
    result = SweepRun(cells, counts["cells"], counts["sources"], time.perf_counter() - t0, out)
    if reduce:
        from fconcepts.sweep_report import write_outputs

        write_outputs(sweep, store, cells)
    return result


def gather(sweep: Sweep, store: Store, cells: list[Cell]
           ) -> list[tuple[Setting, dict[str, dict[str, np.ndarray]], dict | None]]:
    """Each setting's runs (condition -> field -> (runs, ...)) and its source's summary."""
    out = []
    for i, s in enumerate(sweep.settings):
        mine = [c for c in cells if c.setting == i]
        data: dict[str, dict[str, list]] = {c: {f: [] for f in RUN_FIELDS}
                                            for c in s.config.conditions}
        for c in sorted(mine, key=lambda c: c.runs[0]):
            arrays = store.load_cell(c.key)
            require(arrays is not None, f"cell {c.key} of setting {s.swept} is missing from "
                                        f"{store.cells}; rerun the sweep to compute it")
            for f in RUN_FIELDS:
                data[c.condition][f].append(arrays[f])
        stacked = {c: {f: np.concatenate(v) for f, v in d.items()} for c, d in data.items()}
        out.append((s, stacked, store.source_summary(mine[0].source) if mine else None))
    return out
