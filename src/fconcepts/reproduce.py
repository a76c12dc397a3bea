"""``fconcepts reproduce``: the paper's protocol for one case study, end to end, into a folder.

Outputs in ``DIR/<case>/``: ``config.json`` (every parameter, the seed, package and dependency
versions, and the provenance record: digests of the code and of the input files' contents,
:mod:`fconcepts.provenance`), ``source.npz`` (the source's tables), ``hierarchy.json`` (its
concepts, the engine's format), ``runs/`` (one file per finished run, for resuming),
``results.npz`` (per-run episode returns, lengths, cut flags and advised steps of every
condition, shape (runs, episodes)), ``curves.csv`` (run-mean curves with 95 % bands), the
figures, and ``report.md``.

A folder that holds results is resumed only by the same protocol, produced by the same code,
versions and input files; anything else is refused with one line saying what differs, unless
``--overwrite`` (which recomputes).
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from fconcepts import cases, provenance
from fconcepts.conditions import not_applicable
from fconcepts.errors import InputError, require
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
from fconcepts.io import atomic_savez, atomic_write_json, atomic_write_text
from fconcepts.runner import Executor, RunStore, stale_message

log = logging.getLogger(__name__)

#: The layout of a result folder (config.json, source.npz, hierarchy.json, runs/run_k.npz,
#: results.npz); a folder of another layout is refused, never half-read. Layout 2: config.json
#: and every run file carry the provenance record (:mod:`fconcepts.provenance`); a folder of
#: layout 1 cannot be checked against the code, so it is refused too.
LAYOUT = 2

def versions() -> dict[str, str]:
    """Versions of Python, fconcepts and its dependencies: the provenance record's, and
    matplotlib (it only draws, so it does not enter the provenance check)."""
    return provenance.versions(extra=("matplotlib",))


@dataclass
class CaseResult:
    """Everything one case study produced, as arrays (runs, episodes) per condition."""

    config: ProtocolConfig
    source: Source
    data: dict[str, dict[str, np.ndarray]]  # condition -> field -> (runs, episodes)
    folder: Path
    seconds: float
    optimal: np.ndarray | None = None  # (world states, actions), for measurement only
    success_rule: str = ""  # what the world counts as success (FiniteWorld.success_rule)
    # the conditions asked for that cannot run on this world, with the reason (left out)
    not_applicable: dict[str, str] = field(default_factory=dict)


def _holds_results(folder: Path) -> bool:
    """Whether ``folder`` holds results: finished runs or a results file."""
    return (folder / "results.npz").exists() or any((folder / "runs").glob("run_*.npz"))


def _clear_results(folder: Path) -> None:
    """For ``--overwrite``: remove the run files and every output file of ``folder`` at once,
    so that no result of the old parameters sits beside the new config.json."""
    RunStore(folder).clear()
    for p in folder.iterdir():
        if p.is_file():
            p.unlink()


def prepare_folder(folder: Path, cfg: ProtocolConfig, overwrite: bool) -> dict:
    """Create ``folder`` and its config; refuse one holding results of other parameters, or
    produced by other code, versions or input files (:mod:`fconcepts.provenance`), unless
    ``overwrite``, which removes them. Returns the provenance record of ``cfg``."""
    _check_writable(folder)
    record = provenance.record(cfg)  # reads the input files: a missing one fails here
    if _holds_results(folder):  # only results are protected, not a config alone
        why = _why_not_resumable(folder, cfg, record)
        if why is not None:
            if not overwrite:
                raise InputError(why)
            _clear_results(folder)
        stale = RunStore(folder, run_stamp(cfg, record)).stale()
        if stale and not overwrite:
            p, why = stale[0]
            more = f" (and {len(stale) - 1} more run files)" if len(stale) > 1 else ""
            raise InputError(stale_message(f"run file {p}{more}", why))
        for p, _ in stale:
            p.unlink()
    doc = {"format": "fconcepts.reproduce", "version": 1, "layout": LAYOUT,
           "protocol": cfg.to_dict(), "provenance": record, "versions": versions(),
           "command": " ".join(sys.argv)}
    atomic_write_json(folder / "config.json", doc)
    return record


def run_stamp(cfg: ProtocolConfig, record: dict) -> dict:
    """What every run file of ``cfg`` carries: its protocol and provenance record."""
    return {"protocol": cfg.to_dict(), "provenance": record}


def _check_writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-test.{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"output directory {folder} is not writable ({exc.strerror}); "
                         "choose another with --out") from exc


def _why_not_resumable(folder: Path, cfg: ProtocolConfig, record: dict) -> str | None:
    """Why the results in ``folder`` cannot be resumed by ``cfg`` (one line saying what
    differs and how to go on), or None when its config.json is that of ``cfg``, produced by
    this code and these versions from inputs of the same contents."""
    path = folder / "config.json"
    try:
        doc = json.loads(path.read_text())
        layout = doc.get("layout", 1)  # config.json files before layouts were stamped: 1
        old = _normalised(doc["protocol"])
    except FileNotFoundError:
        return (f"{folder} holds results but no config.json; pass --overwrite to replace them, "
                "or choose another --out")
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
        return f"{path} is unreadable ({exc}); pass --overwrite to replace the folder's results"
    if layout == 1:
        return (f"{folder} holds results of an earlier fconcepts (layout 1), which did not "
                "record the code and input files that produced them, so they cannot be "
                "checked against this code: rerun with --overwrite to recompute them, or "
                "choose another --out")
    if layout != LAYOUT:
        return (f"{folder} holds results in layout {layout} of another fconcepts version "
                f"(this one reads layout {LAYOUT}); they cannot be resumed: pass --overwrite to "
                "replace them, or choose another --out")
    if old != cfg.to_dict():
        changed = sorted(k for k in cfg.to_dict() if not isinstance(old, dict)
                         or old.get(k) != cfg.to_dict()[k])
        return (f"{folder} holds results of other parameters (differing: {', '.join(changed)});"
                " pass --overwrite to replace them, or choose another --out")
    stored = doc.get("provenance")
    if not isinstance(stored, dict):
        return stale_message(f"{path}", "records no provenance (the code and input files that "
                                        "produced the results)")
    diffs = provenance.differences(stored, record)
    if diffs:
        return stale_message(f"results in {folder}",
                             f"were produced with {provenance.phrase(diffs)}")
    return None


def _normalised(protocol: dict) -> dict:
    """A saved protocol as this version writes it (an earlier version's reads the same), or
    the saved dict itself when it does not read (it then differs from any protocol)."""
    try:
        return ProtocolConfig.from_dict(protocol).to_dict()
    except (InputError, KeyError, TypeError, ValueError):
        return protocol


def run_case(cfg: ProtocolConfig, out: Path, jobs: int = 1, overwrite: bool = False,
             stream: TextIO | None = None, figures: bool = True, backend: str = "processes",
             address: str | None = None) -> CaseResult:
    """Run the full protocol of ``cfg`` into ``out/<case>``; return the results. ``backend``
    and ``address``: where the runs are computed (:class:`fconcepts.runner.Executor`)."""
    from fconcepts.concept_files import save_hierarchy

    t0 = time.perf_counter()
    world, perceptions = make_case(cfg)  # bad world options fail before the folder is touched
    na = not_applicable(cfg.conditions, world)
    if na:  # left out of this case's runs, reported "n/a" with the reason
        for c, why in na.items():
            log.warning("%s: `%s` n/a: %s", cfg.spec.name, c, why)
        require(len(na) < len(cfg.conditions), f"{cfg.spec.name}: every condition asked for "
                f"is n/a here ({'; '.join(f'{c}: {w}' for c, w in na.items())}): ask for "
                "others")
        cfg = cfg.with_(conditions=tuple(c for c in cfg.conditions if c not in na))
    warning = cases.reward_scale_warning(world, cfg.learner)
    if warning:
        log.warning("%s: %s", cfg.spec.name, warning)
    folder = Path(out) / cfg.spec.name
    record = prepare_folder(folder, cfg, overwrite)
    source = train_source(cfg, world, perceptions)
    # every array file carries the parameters, versions and provenance that produced it
    stamp = {"config_json": np.array(json.dumps({"protocol": cfg.to_dict(),
                                                 "versions": versions(),
                                                 "provenance": record}))}
    atomic_savez(folder / "source.npz", {"Q": source.Q, "U": source.U, "C": source.C,
                                         "returns": source.returns,
                                         "steps": np.array(source.steps, np.int64), **stamp})
    save_hierarchy(source.hierarchy, folder / "hierarchy.json",
                   metadata={"case": cfg.spec.name, "protocol": cfg.to_dict(),
                             "provenance": record})
    ctx = case_context(cfg, world, perceptions, source)
    run_seeds = cfg.seeds.runs(cfg.runs)
    optimal = optimal_actions(world, cfg.learner.gamma) if cfg.learner.gamma < 1 else None

    def make_run():
        return lambda k, conditions: run_one(cfg, ctx, run_seeds[k], optimal, conditions)

    keys = [f"{c}/{f}" for c in cfg.conditions for f in RUN_FIELDS]
    store = RunStore(folder, run_stamp(cfg, record))
    runs = Executor(jobs, backend, stream=stream, address=address).run(
        make_run, cfg.runs, store, keys, cfg.conditions, label=cfg.spec.name)
    data = {c: {f: np.stack([runs[k][f"{c}/{f}"] for k in range(cfg.runs)]) for f in RUN_FIELDS}
            for c in cfg.conditions}
    atomic_savez(folder / "results.npz",
                 {**{f"{c}_{f}": data[c][f] for c in cfg.conditions for f in RUN_FIELDS},
                  **stamp})
    write_curves(folder / "curves.csv", data)
    result = CaseResult(cfg, source, data, folder, time.perf_counter() - t0, optimal,
                        world.success_rule, na)
    from fconcepts.report import write_report

    write_report(result, world, perceptions, figures=figures)
    if cfg.spec.checks is not None and figures:  # the case's own checks (Case.checks)
        lines = cfg.spec.checks(result, world, perceptions, jobs=jobs)
        atomic_write_text(folder / "checks.md", "\n".join(lines) + "\n")
        report = folder / "report.md"
        atomic_write_text(report, report.read_text() + "\n" + "\n".join(lines) + "\n")
    return result


def write_curves(path: Path, data: dict[str, dict[str, np.ndarray]]) -> None:
    """``curves.csv``: episode, then per condition the run-mean return and its 95 % band."""
    from fconcepts.metrics import mean_band

    cols, header = [], ["episode"]
    for c, d in data.items():
        mean, lo, hi = mean_band(d["returns"])
        cols += [mean, lo, hi]
        header += [f"{c}_mean", f"{c}_ci_low", f"{c}_ci_high"]
    n = len(cols[0])
    table = np.column_stack([np.arange(1, n + 1), *cols])
    lines = [",".join(header)] + [",".join([str(int(r[0]))] + [repr(float(v)) for v in r[1:]])
                                  for r in table]
    atomic_write_text(path, "\n".join(lines) + "\n")


def load_config(path: Path) -> ProtocolConfig:
    """The protocol saved in a ``config.json`` (for ``--from``)."""
    try:
        doc = json.loads(Path(path).read_text())
    except FileNotFoundError as exc:
        raise InputError(f"config file {path} not found") from exc
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise InputError(f"config file {path} is not valid JSON ({exc})") from exc
    except OSError as exc:
        raise InputError(f"config file {path} cannot be read ({exc.strerror})") from exc
    require(isinstance(doc, dict) and doc.get("format") == "fconcepts.reproduce",
            f"{path} is not an fconcepts reproduce config (format 'fconcepts.reproduce')")
    require(doc.get("version") == 1, f"{path}: unsupported config version {doc.get('version')}")
    try:
        return ProtocolConfig.from_dict(doc["protocol"])
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: malformed protocol ({exc})") from exc
