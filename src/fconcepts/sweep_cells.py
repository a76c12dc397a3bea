"""The cells and sources of a sweep (:mod:`fconcepts.sweep`): their keys and their tasks.

A *cell* (:class:`Cell`) is one condition of one setting on a block of runs (:func:`blocks`:
from the content only, never from the number of workers), keyed by a digest of everything that
determines its result (:func:`cell_key`: the protocol without its run count and condition list,
input files by their contents, the condition, the runs, the code digest and the versions); a
*source* is keyed likewise by what its training and clustering read (:func:`source_key`), so
that it is trained once per distinct source and shared by every cell that uses it.
:func:`plan` lists a sweep's cells and its distinct sources.

The tasks are pure, content in and result out (:func:`source_task`, :func:`cell_task`): the
driver (:mod:`fconcepts.sweep_run`) runs them on the backends of :mod:`fconcepts.backends` and
alone writes their results.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fconcepts import provenance
from fconcepts.evaluation import optimal_actions
from fconcepts.experiments import (
    RUN_FIELDS,
    ProtocolConfig,
    Source,
    case_context,
    make_case,
    run_one,
    train_source,
)

if TYPE_CHECKING:
    from fconcepts.sweep import Sweep

#: Episodes a cell holds at least by default (``block_runs = 0``): about 0.2 s of work.
BLOCK_EPISODES = 5000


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
