"""``fconcepts sensitivity``: how the transfer gain moves with the method's choices.

Each variant changes one thing of the case's protocol (thresholds scaled, BSAS order, U0, K,
action_values, concept_uncertainty, transfer temperature, MBSAS, the source's training length
and seed) and runs ``none`` and ``hierarchy`` on the same paired runs. Reported per variant:
concepts per level, and the gain of ``hierarchy`` over ``none`` (jumpstart, total reward, the
per-run episodes to 50 % of max) with paired bootstrap 95 % intervals (one resampling of the
variant's runs, :mod:`fconcepts.transfer_metrics`); for the 20 shuffled orders and the
sources, the mean and spread of the gain, and the gain pooled over them with a nested
bootstrap (orders or sources, then runs within each), whose interval covers the spread between
sources that one source's interval cannot show.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fconcepts import cases, seeding
from fconcepts.experiments import ProtocolConfig
from fconcepts.io import atomic_write_text
from fconcepts.learning import LearnerConfig
from fconcepts.transfer_metrics import transfer_metrics

log = logging.getLogger(__name__)

N_ORDERS = 20
N_SOURCES = 5
#: The groups whose variants are pooled (with the base variant for the sources: each is one
#: more draw of the source) in a nested bootstrap.
POOLED = ("order", "source_seed")


@dataclass(frozen=True)
class Variant:
    """One changed protocol: its group, label and configuration."""

    group: str
    label: str
    config: ProtocolConfig


def variants(base: ProtocolConfig) -> list[Variant]:
    """The sensitivity variants of ``base`` (which runs ``none`` and ``hierarchy``)."""
    b = replace(base, conditions=("none", "hierarchy"))
    lr = b.learner

    def with_learner(**kw) -> ProtocolConfig:
        return replace(b, learner=LearnerConfig(**{**lr.to_dict(), **kw}))

    paper = b.case in cases.builtin_names()  # a case study of the paper's, or another
    out = [Variant("base", "paper defaults" if paper else "the case's defaults", b)]
    for f in (0.5, 2.0):
        out.append(Variant("thresholds", f"x {f:g}",
                           replace(b, thresholds=tuple(t * f for t in b.thresholds))))
    out += [Variant("order", f"shuffle seed {k}", replace(b, order="shuffle", order_seed=k))
            for k in range(1, N_ORDERS + 1)]
    for u0 in (10.0, 100.0, 10000.0):
        out.append(Variant("U0", f"U0 = {u0:g}", with_learner(U0=u0)))
    for k in (0.1, 10.0):
        out.append(Variant("K", f"K = {k:g}", with_learner(K=k)))
    out.append(Variant("action_values", "centre", replace(b, action_values="centre")))
    out.append(Variant("concept_uncertainty", "spread+centre",
                       replace(b, concept_uncertainty="spread+centre")))
    for tau in (1.0, 0.1, 0.01):
        out.append(Variant("transfer_tau", f"tau = {tau:g}", replace(b, transfer_tau=tau)))
    out.append(Variant("algorithm", "mbsas", replace(b, algorithm="mbsas")))
    for f in (0.1, 0.5):
        out.append(Variant("source_episodes", f"x {f:g}",
                           replace(b, source_episodes=max(1, int(b.source_episodes * f)))))
    out += [Variant("source_seed", f"source seed {seed}", replace(b, source_seed=seed))
            for seed in other_sources(b)]
    return out


def other_sources(b: ProtocolConfig, n: int = N_SOURCES) -> list[int]:
    """The source seeds of the ``source_seed`` group (and of ``compare --sources``): 1001..
    in development, the sources of the next evaluation indices under the evaluation protocol
    (SPEC 10)."""
    if b.evaluation is None:
        return [1000 + k for k in range(1, n + 1)]
    return [seeding.evaluation(b.evaluation + k)[1] for k in range(1, n + 1)]


@dataclass(frozen=True)
class Outcome:
    """What one variant gave: paired gains of ``hierarchy`` over ``none`` as (value, ci_low,
    ci_high), and the per-run returns (for pooling over orders and sources)."""

    variant: Variant
    concepts: tuple[int, ...]
    jumpstart: tuple[float, float, float]  # gain, ci_low, ci_high
    total_reward: tuple[float, float, float]
    time_to_50: tuple[float, float, float]  # hierarchy's per-run (KM) median episodes
    time_to_50_none: float  # none's
    returns: dict[str, np.ndarray] | None = None


def _triple(r) -> tuple[float, float, float]:
    return (r.value, r.ci_low, r.ci_high)


def run_variants(base: ProtocolConfig, out: Path, jobs: int = 1, overwrite: bool = False,
                 n_resamples: int = 500, groups: tuple[str, ...] | None = None,
                 backend: str = "processes", address: str | None = None) -> list[Outcome]:
    """Run every variant of ``base`` into ``out/<case>/<group>-<i>/`` (on ``backend``:
    :class:`fconcepts.runner.Executor`)."""
    from fconcepts.reproduce import run_case

    outcomes = []
    chosen = [v for v in variants(base)
              if groups is None or v.group in groups or v.group == "base"]
    for i, v in enumerate(chosen):
        folder = Path(out) / base.spec.name / "variants" / f"{i:02d}-{v.group}"
        res = run_case(v.config, folder, jobs=jobs, overwrite=overwrite, figures=False,
                       backend=backend, address=address)
        returns = {c: d["returns"] for c, d in res.data.items()}
        rows = {(r.condition, r.metric): r for r in transfer_metrics(
            base.spec.name, returns, n_resamples=n_resamples, seed=base.seeds.bootstrap(),
            levels=(0.5,))}
        outcomes.append(Outcome(
            v, tuple(len(lv.concepts) for lv in res.source.hierarchy.levels),
            _triple(rows[("hierarchy", "jumpstart")]),
            _triple(rows[("hierarchy", "total_reward_gain")]),
            _triple(rows[("hierarchy", "time_to_50_runs")]),
            rows[("none", "time_to_50_runs")].value,
            returns if v.group in POOLED or v.group == "base" else None))
        log.info("%s %s: jumpstart %+.1f", v.group, v.label, outcomes[-1].jumpstart[0])
    return outcomes


def pooled(outcomes: list[Outcome], group: str, n_resamples: int = 1000, seed=0
           ) -> dict | None:
    """The gain of ``hierarchy`` over ``none`` pooled over the variants of ``group`` (for the
    sources, the base variant's source too): each variant's runs a group of a nested
    bootstrap (variants with replacement, then runs within each), the mean over all runs."""
    sel = [o for o in outcomes if o.variant.group == group and o.returns is not None]
    if group == "source_seed":
        sel = [o for o in outcomes if o.variant.group == "base" and o.returns] + sel
    if len(sel) < 2:
        return None
    n = sel[0].returns["none"].shape[0]
    returns = {c: np.concatenate([o.returns[c] for o in sel]) for c in ("none", "hierarchy")}
    rows = {(r.condition, r.metric): r for r in transfer_metrics(
        "pooled", returns, n_resamples=n_resamples, seed=seed, levels=(0.5,),
        groups=np.repeat(np.arange(len(sel)), n))}
    return {"variants": len(sel),
            "jumpstart": _triple(rows[("hierarchy", "jumpstart")]),
            "total_reward": _triple(rows[("hierarchy", "total_reward_gain")])}


def _spread(values: list[float]) -> str:
    a = np.asarray(values, dtype=float)
    return (f"mean {a.mean():+.1f}, sd {a.std(ddof=1) if a.size > 1 else 0.0:.1f}, "
            f"min {a.min():+.1f}, max {a.max():+.1f}")


def _ep(e: float) -> str:
    return "not reached" if np.isinf(e) else f"{e:.0f}"


def write_sensitivity(outcomes: list[Outcome], path: Path) -> None:
    """``sensitivity.md``: a table per group, and the spread over orders and sources."""
    base = outcomes[0].variant.config
    lines = [f"# {base.spec.name}: sensitivity of the transfer gain", "",
             f"Each variant: `none` and `hierarchy`, {base.runs} paired runs x {base.episodes} "
             f"episodes, {base.seeds_line()}. Gain = `hierarchy` minus `none`, run by run; "
             "intervals are paired bootstrap 95 % intervals (BCa; one resampling of the "
             "variant's runs). Jumpstart: episodes 1-10; total reward: the summed return of a "
             "run; time to 50 %: the Kaplan-Meier median of the per-run episodes to 50 % of "
             "max (SPEC 8 levels, a 10-episode moving mean; runs that never reach it "
             "censored, \"not reached\" when half of them never do).", "",
             "| group | variant | concepts per level | jumpstart gain | total reward gain | "
             "time to 50 % (hierarchy / none) |", "|---|---|---|---|---|---|"]
    for o in outcomes:
        j, t, e = o.jumpstart, o.total_reward, o.time_to_50
        lines.append(f"| {o.variant.group} | {o.variant.label} | "
                     f"{', '.join(map(str, o.concepts))} | {j[0]:+.1f} [{j[1]:+.1f}, {j[2]:+.1f}]"
                     f" | {t[0]:+.0f} [{t[1]:+.0f}, {t[2]:+.0f}] | {_ep(e[0])} / "
                     f"{_ep(o.time_to_50_none)} |")
    lines += ["", "## Spread, and the gain pooled over orders and sources", ""]
    for group, what in (("order", "20 shuffled BSAS orders"), ("source_seed", "5 sources")):
        sel = [o for o in outcomes if o.variant.group == group]
        if sel:
            counts = np.array([o.concepts[0] for o in sel])
            lines.append(f"- {what}: jumpstart gain {_spread([o.jumpstart[0] for o in sel])}; "
                         f"total reward gain {_spread([o.total_reward[0] for o in sel])}; "
                         f"level-1 concepts mean {counts.mean():.1f}, sd "
                         f"{counts.std(ddof=1) if counts.size > 1 else 0.0:.1f}.")
        pool = pooled(outcomes, group, seed=base.seeds.bootstrap())
        if pool is not None:
            j, t = pool["jumpstart"], pool["total_reward"]
            lines.append(
                f"  Pooled over the {pool['variants']} "
                + ("orders" if group == "order" else "sources (the base one included)")
                + f", nested bootstrap ({'orders' if group == 'order' else 'sources'}, then "
                f"runs): jumpstart gain {j[0]:+.1f} [{j[1]:+.1f}, {j[2]:+.1f}], total reward "
                f"gain {t[0]:+.0f} [{t[1]:+.0f}, {t[2]:+.0f}].")
    atomic_write_text(Path(path), "\n".join(lines) + "\n")
