"""The one command layer of ``reproduce``, ``compare`` and ``sensitivity``.

Their flags are generated from the configuration dataclasses (:class:`ProtocolConfig`, its
nested :class:`~fconcepts.learning.LearnerConfig` and
:class:`~fconcepts.conditions_base.ConditionParams`): a field becomes ``--kebab-case``, its type
the flag's parser (its metadata's ``choices``, the flag's choices), and its entry in the class's
numpydoc ``Parameters`` section the help text. A new parameter is one field. The case's world
options become flags too (``--noise``, ``--map``, ... from the built-in cases' records, and
``--option NAME=VALUE`` for any case's). Every flag defaults to "not given", so the
configuration's own defaults (or the case's) apply.

One loop serves the three commands: the configurations the flags name (one per case, or the
one saved in ``--from``), each run by the command's ``run_case`` through one executor
(:mod:`fconcepts.runner`), then the command's ``finish``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fconcepts import cases
from fconcepts.cli import parse_assignments, parse_list, unknown_case
from fconcepts.conditions_base import ConditionParams
from fconcepts.errors import InputError, require
from fconcepts.experiments import ProtocolConfig, make_case
from fconcepts.learning import LearnerConfig

# fields that are not flags of their own: the positional case, and the nested dataclasses
# (their fields are flags) and the world options (flags of their own, below)
_NOT_FLAGS = {"case", "learner", "condition_params", "options"}


def field_help(cls: type) -> dict[str, str]:
    """Each field's help: its entry in the numpydoc ``Parameters`` section of ``cls``."""
    doc = cls.__doc__ or ""
    section = doc.split("Parameters\n", 1)[-1].split("\n    ----------\n", 1)[-1]
    out: dict[str, str] = {}
    names: list[str] = []
    for line in section.splitlines():
        head = re.match(r"^    (\w[\w, ]*?) : (.*)$", line)
        if head:
            names = [n.strip() for n in head.group(1).split(",")]
            for n in names:
                out[n] = ""
        elif line.startswith("        ") and names:
            for n in names:
                out[n] = (out[n] + " " + line.strip()).strip()
        elif line.strip() and not line.startswith(" "):
            break
    return out


def _plain(text: str) -> str:
    """Help text without reST markup (``:mod:`x``` and ````x```` become ``x``)."""
    return re.sub(r"(?::\w+:)?`+([^`]*)`+", r"\1", text)


def number_type(kind: type, flag: str, low: int | None = None) -> Callable[[str], Any]:
    """An argparse ``type`` reading ``kind`` (int or float) for ``flag``: floats finite,
    values at least ``low``; the parser's ``kind`` attribute says which (the CLI's tests
    find every number flag by it)."""
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{flag} must be {what}, got {text!r}") from None
        if kind is float and not np.isfinite(v):
            raise argparse.ArgumentTypeError(f"{flag} must be finite, got {text!r}")
        if low is not None and v < low:
            raise argparse.ArgumentTypeError(f"{flag} must be at least {low}, got {v}")
        return v
    parse.kind = kind  # type: ignore[attr-defined]
    return parse


def _tuple(item: type, flag: str) -> Callable[[str], tuple]:
    def parse(text: str):
        try:
            return parse_list(text, flag, item)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parse.kind, parse.item = tuple, item  # type: ignore[attr-defined]
    return parse


def _flag_spec(name: str, hint: Any, choices: tuple | None = None) -> dict[str, Any]:
    """``add_argument`` keywords for a field of type ``hint`` (``choices``: its metadata's)."""
    flag = "--" + name.replace("_", "-")
    if choices is not None:
        return {"choices": choices}
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):  # X | None
        hint = next(a for a in args if a is not type(None))
        args = typing.get_args(hint)
    if typing.get_origin(hint) is tuple:
        return {"type": _tuple(args[0], flag), "metavar": "A,B,..."}
    if hint is int:  # counts are at least 1 (the convention of every config); seeds: checked
        seedlike = name.endswith("seed") or name == "evaluation"
        return {"type": number_type(int, flag, None if seedlike else 1)}  # by it
    if hint is float:
        return {"type": number_type(float, flag)}
    return {"type": str}


def _config_flags(p: argparse.ArgumentParser, cls: type, skip: set[str],
                  defaults: dict[str, Any], group_title: str) -> None:
    group = p.add_argument_group(group_title)
    helps = field_help(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        default = defaults.get(f.name, f.default)
        shown = "" if default is dataclasses.MISSING or default in ((), None) else \
            f" (default {','.join(map(str, default)) if isinstance(default, tuple) else default})"
        group.add_argument("--" + f.name.replace("_", "-"), dest=f.name, default=None,
                           help=_plain(helps.get(f.name, "")) + shown,
                           **_flag_spec(f.name, hints[f.name], f.metadata.get("choices")))


def _option_flags(p: argparse.ArgumentParser) -> None:
    """The world options of the built-in cases as flags, and ``--option NAME=VALUE``."""
    group = p.add_argument_group("case options (each for the cases that take it)")
    seen: dict[str, list[cases.CaseOption]] = {}
    names: dict[str, list[str]] = {}
    for name in cases.builtin_names():
        for opt, spec in cases.get(name).options.items():
            seen.setdefault(opt, []).append(spec)
            names.setdefault(opt, []).append(name)
    for opt, specs in seen.items():  # the values are read (and checked) by each case's option
        spec = specs[-1]
        choices = None if any(s.choices is None for s in specs) else \
            tuple(dict.fromkeys(c for s in specs for c in s.choices))
        kw: dict[str, Any] = {"choices": choices} if choices else \
            {"type": number_type(float, f"--{opt}") if spec.kind == "float" else str}
        group.add_argument(f"--{opt.replace('_', '-')}", dest=f"option_{opt}", default=None,
                           metavar=None if choices else opt.upper(),
                           help=f"{spec.help} ({', '.join(names[opt])})",
                           **kw)
    group.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                       help="a world option of any case, e.g. of your own case's")


def add_protocol_arguments(p: argparse.ArgumentParser, defaults: dict[str, Any]) -> None:
    """The flags of every experiment command, generated from the configuration classes."""
    p.add_argument("case", nargs="?", help="a case study (" + ", ".join(cases.names())
                   + "), 'all' for the built-in ones, or your own as module:name")
    p.add_argument("--jobs", type=number_type(int, "--jobs", 1), default=None,
                   help="processes (default: all cores)")
    p.add_argument("--out", default=defaults.get("out", "results"),
                   help=f"output folder (default {defaults.get('out', 'results')})")
    p.add_argument("--overwrite", action="store_true",
                   help="replace results of other parameters in the output folder")
    p.add_argument("--from", dest="from_config", metavar="CONFIG",
                   help="rerun the protocol saved in a config.json")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--dry-run", action="store_true",
                   help="check the flags, the case and the sizes, say what would run, and "
                        "run nothing")
    from fconcepts.cli_sweep import add_backend_arguments

    add_backend_arguments(p)
    _config_flags(p, ProtocolConfig, _NOT_FLAGS, defaults, "protocol")
    _config_flags(p, LearnerConfig, set(), {}, "learner (both agents; default: the case's "
                                               "or the paper's)")
    _config_flags(p, ConditionParams, set(), {}, "condition parameters")
    _option_flags(p)


def _given(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    return {f.name: getattr(args, f.name) for f in dataclasses.fields(cls)
            if f.name not in _NOT_FLAGS and getattr(args, f.name, None) is not None}


def _options(args: argparse.Namespace) -> dict[str, Any]:
    opts = {k[len("option_"):]: v for k, v in vars(args).items()
            if k.startswith("option_") and v is not None}
    return {**opts, **parse_assignments(args.option)}


def configs_from_args(args: argparse.Namespace, defaults: dict[str, Any] | None = None
                      ) -> list[ProtocolConfig]:
    """One protocol per case the flags name (or the one saved in ``--from``)."""
    if args.from_config:
        from fconcepts.reproduce import load_config

        return [load_config(Path(args.from_config))]
    require(args.case is not None, "name a case (" + ", ".join(cases.names()) + ", all, or "
            "module:name) or pass --from")
    why = unknown_case(args.case, all_too=True)
    require(why is None, f"argument case: {why}")
    names = cases.builtin_names() if args.case == "all" else (args.case,)
    given = {**{k: v for k, v in (defaults or {}).items() if k != "out"},
             **_given(args, ProtocolConfig)}
    for key in ("thresholds", "concepts"):
        require(given.get(key) is None or len(names) == 1,
                f"--{key} needs a single case, not 'all'")
    learner, params = _given(args, LearnerConfig), _given(args, ConditionParams)
    opts = _options(args)
    specs = [cases.get(name) for name in names]
    unknown = sorted(set(opts) - {k for case in specs for k in case.options})
    require(not unknown, f"case {specs[0].name!r} takes no option {', '.join(unknown)}; its "
                         f"options are {', '.join(specs[0].options) or 'none'}" if len(specs) == 1
            else f"no case of {', '.join(names)} takes option {', '.join(unknown)}")
    return [ProtocolConfig(case=name, **given,
                           options={k: v for k, v in opts.items() if k in case.options},
                           learner=dataclasses.replace(case.learner or LearnerConfig(),
                                                       **learner),
                           condition_params=ConditionParams(**params))
            for name, case in zip(names, specs, strict=True)]


# ---- limits: what this machine can hold, what the kernels can count ----------------------------

INT64_MAX = int(np.iinfo(np.int64).max)  # the kernels count in 64-bit integers
JOBS_PER_CORE = 8  # --jobs beyond this only adds processes (each a copy of the case) to wait
# Bytes the protocol holds at least (measured on CPython 3.11 and numpy 2, rounded up): an
# episode of a run and condition (its five per-episode arrays, 33 bytes, held twice while the
# runs are gathered), a run and condition (the arrays' own overhead), a run (its seed), an
# episode of the source, a greedy roll-out; for the BCa intervals of compare and sensitivity a
# run of a bootstrap resample (its index and value) and a pair of runs (the jackknife's n x n).
EPISODE_BYTES, CELL_BYTES, RUN_BYTES = 66, 2048, 1024
SOURCE_EPISODE_BYTES, ROLLOUT_BYTES, RESAMPLE_BYTES, JACKKNIFE_BYTES = 66, 17, 16, 25


def physical_memory() -> int | None:
    """This machine's memory in bytes (None where the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def _size(n: int) -> str:
    """Bytes in MiB or GiB, three digits; any integer (beyond a float's range too)."""
    if n < 2**30:
        return f"{n / 2**20:.3g} MiB"
    gib = n >> 30
    if gib < 10**15:
        return f"{n / 2**30:.3g} GiB"
    digits = str(gib)
    mantissa = f"{digits[0]}.{digits[1:3]}".rstrip("0").rstrip(".")
    return f"{mantissa}e+{len(digits) - 1} GiB"


def memory_needed(cfg: ProtocolConfig, resamples: int = 0) -> list[tuple[str, str, int]]:
    """What the protocol's arrays need at least: (what, the flags that size it, bytes) per
    part; ``resamples``: the bootstrap resamples of the BCa intervals (0: none computed)."""
    r, e, c = cfg.runs, cfg.episodes, len(cfg.conditions)
    parts = [(f"{r} runs x {e} episodes x {c} conditions would need about {{need}} for the "
              f"per-run arrays ({EPISODE_BYTES} bytes an episode of a run and condition)",
              "--runs, --episodes or the --conditions",
              r * (RUN_BYTES + c * (CELL_BYTES + e * EPISODE_BYTES))),
             (f"{cfg.source_episodes} source episodes would need about {{need}} for the "
              f"source's arrays ({SOURCE_EPISODE_BYTES} bytes an episode)", "--source-episodes",
              cfg.source_episodes * SOURCE_EPISODE_BYTES),
             (f"{cfg.greedy_episodes} greedy roll-outs would need about {{need}} "
              f"({ROLLOUT_BYTES} bytes a roll-out)", "--greedy-episodes",
              cfg.greedy_episodes * ROLLOUT_BYTES)]
    if resamples:
        parts.append((f"bootstrap intervals of {resamples} resamples over {r} runs would need "
                      f"about {{need}} ({RESAMPLE_BYTES} bytes a run of a resample, "
                      f"{JACKKNIFE_BYTES} a pair of runs)", "--resamples or --runs",
                      r * (resamples * RESAMPLE_BYTES + r * JACKKNIFE_BYTES)))
    return parts


def check_limits(cfg: ProtocolConfig, resamples: int = 0) -> None:
    """Refuse, before any work, a protocol whose arrays cannot fit in this machine's memory
    (:func:`memory_needed`) or whose counts overflow the kernels' 64-bit integers: an
    :class:`InputError` naming the limit and the flags to lower."""
    parts = memory_needed(cfg, resamples)
    total, memory = sum(p[2] for p in parts), physical_memory()
    if memory is not None and total > memory:
        what, flags, need = max(parts, key=lambda p: p[2])
        whole = f" (the protocol {_size(total)} in all)" if need < memory else ""
        raise InputError(f"{cfg.spec.name}: {what.format(need=_size(need))}{whole}, more than "
                         f"this machine's memory of {_size(memory)}; lower {flags}")
    for owner in (cfg, cfg.learner, cfg.condition_params):
        for f in dataclasses.fields(owner):
            v = getattr(owner, f.name)
            if isinstance(v, int | np.integer) and not isinstance(v, bool) \
                    and not f.name.endswith("seed"):  # seeds: their ranges (SPEC 10)
                require(v <= INT64_MAX, f"{f.name} must be at most {INT64_MAX} (the kernels "
                                        f"count in 64-bit integers), got {v}")


def check_jobs(jobs: int | None) -> int:
    """The processes to use: ``jobs``, or all cores; at most :data:`JOBS_PER_CORE` per core."""
    cores = os.cpu_count() or 1
    limit = JOBS_PER_CORE * cores
    require(jobs is None or jobs <= limit,
            f"--jobs must be at most {limit} ({JOBS_PER_CORE} per core of this machine's "
            f"{cores}), got {jobs}")
    return jobs or cores


@dataclass(frozen=True)
class ExperimentCommand:
    """An experiment command: its name, defaults, extra flags and what it does per case.

    ``prepare(cfg)`` adjusts each configuration before it is checked (``compare`` adds its
    baseline); ``run_case(cfg, args, jobs)`` runs one configuration and returns what
    ``finish(outs, cfgs, args)`` gathers (or prints). ``resamples``: the bootstrap resamples
    of the command's BCa intervals when it has no ``--resamples`` flag (for the size check).
    """

    name: str
    help: str
    description: str
    run_case: Callable[[ProtocolConfig, argparse.Namespace, int], Any]
    defaults: dict[str, Any] = field(default_factory=dict)
    extra: Callable[[argparse.ArgumentParser], None] | None = None
    finish: Callable[[list, list[ProtocolConfig], argparse.Namespace], None] | None = None
    prepare: Callable[[ProtocolConfig], ProtocolConfig] | None = None
    resamples: int = 0

    def register(self, sub: argparse._SubParsersAction) -> None:
        """Add the command to the CLI."""
        p = sub.add_parser(self.name, help=self.help, description=self.description)
        add_protocol_arguments(p, self.defaults)
        if self.extra is not None:
            self.extra(p)
        p.set_defaults(func=self.run)

    def configs(self, args: argparse.Namespace) -> list[ProtocolConfig]:
        """The configurations the flags name, prepared and checked against the limits
        (:func:`check_limits`): every check there is, before any work."""
        cfgs = configs_from_args(args, self.defaults)
        if self.prepare is not None:
            cfgs = [self.prepare(cfg) for cfg in cfgs]
        resamples = getattr(args, "resamples", None) or self.resamples
        for cfg in cfgs:
            check_limits(cfg, resamples)
        return cfgs

    def run(self, args: argparse.Namespace) -> int:
        """The one loop: every configuration the flags name, then ``finish``."""
        jobs = check_jobs(args.jobs)
        cfgs = self.configs(args)
        from fconcepts.backends import make_backend

        make_backend(args.backend, jobs, args.address)  # a missing Ray: said before any work
        if args.dry_run:
            return self.dry_run(cfgs, args)
        outs = [self.run_case(cfg, args, jobs) for cfg in cfgs]
        if self.finish is not None:
            self.finish(outs, cfgs, args)
        return 0

    def dry_run(self, cfgs: list[ProtocolConfig], args: argparse.Namespace) -> int:
        """``--dry-run``: build each case's world (its options checked), say what would run."""
        resamples = getattr(args, "resamples", None) or self.resamples
        for cfg in cfgs:
            make_case(cfg)
            need = sum(p[2] for p in memory_needed(cfg, resamples))
            print(f"{cfg.spec.name}: would run {', '.join(cfg.conditions)} on {cfg.runs} "
                  f"paired runs x {cfg.episodes} episodes (at least {_size(need)} of memory) "
                  f"into {Path(args.out) / cfg.spec.name}; nothing run (--dry-run)")
        return 0
