"""``fconcepts sensitivity``: how the transfer gain moves with the method's choices.

Each variant changes one thing of the case's protocol (thresholds scaled, BSAS order, U0, K,
action_values, concept_uncertainty, transfer temperature, MBSAS, the source's training length
and seed) and runs ``none`` and ``hierarchy`` on the same paired runs. Reported per variant:
concepts per level, and the gain of ``hierarchy`` over ``none`` (jumpstart, total reward,
episodes to 50 % of max) with bootstrap 95 % intervals; for the 20 shuffled orders and the 5
sources, the mean and spread of the gain.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fconcepts import seeding
from fconcepts.experiments import ProtocolConfig
from fconcepts.io import atomic_write_text
from fconcepts.learning import LearnerConfig
from fconcepts.metrics import transfer_metrics

log = logging.getLogger(__name__)

N_ORDERS = 20
N_SOURCES = 5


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

    out = [Variant("base", "paper defaults", b)]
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
            for seed in _other_sources(b)]
    return out


def _other_sources(b: ProtocolConfig) -> list[int]:
    """The source seeds of the ``source_seed`` group: 1001.. in development, the sources of
    the next evaluation indices under the evaluation protocol (SPEC 10)."""
    if b.evaluation is None:
        return [1000 + k for k in range(1, N_SOURCES + 1)]
    return [seeding.evaluation(b.evaluation + k)[1] for k in range(1, N_SOURCES + 1)]


@dataclass(frozen=True)
class Outcome:
    """What one variant gave."""

    variant: Variant
    concepts: tuple[int, ...]
    jumpstart: tuple[float, float, float]  # gain, ci_low, ci_high
    total_reward: tuple[float, float, float]
    time_to_50: tuple[float, float, float]  # hierarchy's episodes, and none's in [1]
    time_to_50_none: float


def run_variants(base: ProtocolConfig, out: Path, jobs: int = 1, overwrite: bool = False,
                 n_resamples: int = 500, groups: tuple[str, ...] | None = None
                 ) -> list[Outcome]:
    """Run every variant of ``base`` into ``out/<case>/<group>-<i>/``."""
    from fconcepts.reproduce import run_case

    outcomes = []
    chosen = [v for v in variants(base)
              if groups is None or v.group in groups or v.group == "base"]
    for i, v in enumerate(chosen):
        folder = Path(out) / base.spec.name / "variants" / f"{i:02d}-{v.group}"
        res = run_case(v.config, folder, jobs=jobs, overwrite=overwrite, figures=False)
        rows = {(r.condition, r.metric): r for r in transfer_metrics(
            base.spec.name, {c: d["returns"] for c, d in res.data.items()},
            n_resamples=n_resamples, seed=base.seeds.bootstrap())}

        def triple(metric, rows=rows):
            r = rows[("hierarchy", metric)]
            return (r.value, r.ci_low, r.ci_high)

        none_area = rows[("none", "total_reward")].value
        tr = rows[("hierarchy", "total_reward")]
        outcomes.append(Outcome(
            v, tuple(len(lv.concepts) for lv in res.source.hierarchy.levels),
            triple("jumpstart"),
            (tr.value - none_area, tr.ci_low - none_area, tr.ci_high - none_area),
            triple("time_to_50"), rows[("none", "time_to_50")].value))
        log.info("%s %s: jumpstart %+.1f", v.group, v.label, outcomes[-1].jumpstart[0])
    return outcomes


def _spread(values: list[float]) -> str:
    a = np.asarray(values, dtype=float)
    return (f"mean {a.mean():+.1f}, sd {a.std(ddof=1) if a.size > 1 else 0.0:.1f}, "
            f"min {a.min():+.1f}, max {a.max():+.1f}")


def write_sensitivity(outcomes: list[Outcome], path: Path) -> None:
    """``sensitivity.md``: a table per group, and the spread over orders and sources."""
    base = outcomes[0].variant.config
    lines = [f"# {base.spec.name}: sensitivity of the transfer gain", "",
             f"Each variant: `none` and `hierarchy`, {base.runs} paired runs x {base.episodes} "
             f"episodes, root seed {base.seed}. Gain = `hierarchy` minus `none`; intervals are "
             "bootstrap 95 % intervals over runs. Jumpstart: episodes 1-10; total reward: the "
             "summed return of a run; time to 50 %: episodes to 50 % of max (SPEC 8, 0 = "
             "never).", "",
             "| group | variant | concepts per level | jumpstart gain | total reward gain | "
             "time to 50 % (hierarchy / none) |", "|---|---|---|---|---|---|"]
    for o in outcomes:
        j, t, e = o.jumpstart, o.total_reward, o.time_to_50
        lines.append(f"| {o.variant.group} | {o.variant.label} | "
                     f"{', '.join(map(str, o.concepts))} | {j[0]:+.1f} [{j[1]:+.1f}, {j[2]:+.1f}]"
                     f" | {t[0]:+.0f} [{t[1]:+.0f}, {t[2]:+.0f}] | {e[0]:.0f} / "
                     f"{o.time_to_50_none:.0f} |")
    lines += ["", "## Spread", ""]
    for group, what in (("order", "20 shuffled BSAS orders"), ("source_seed", "5 sources")):
        sel = [o for o in outcomes if o.variant.group == group]
        if sel:
            counts = np.array([o.concepts[0] for o in sel])
            lines.append(f"- {what}: jumpstart gain {_spread([o.jumpstart[0] for o in sel])}; "
                         f"total reward gain {_spread([o.total_reward[0] for o in sel])}; "
                         f"level-1 concepts mean {counts.mean():.1f}, sd "
                         f"{counts.std(ddof=1) if counts.size > 1 else 0.0:.1f}.")
    atomic_write_text(Path(path), "\n".join(lines) + "\n")
