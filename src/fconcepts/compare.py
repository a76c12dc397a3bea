"""``fconcepts compare``: every condition on a case study, with the field's transfer metrics.

Runs the protocol of :mod:`fconcepts.reproduce` with the chosen conditions (resumable, paired
runs), then writes into the case's folder ``metrics.csv`` (columns ``case, condition, metric,
value, ci_low, ci_high, p_value, p_holm, ci_method``), ``compare.md`` (the paired tables of
differences to ``none``, non-inferiority, times, advice quality per level, what each condition
is) and the learning-curve figures. The tables' formatting is :mod:`fconcepts.compare_tables`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from fconcepts.compare_tables import (
    BASELINE,
    CSV_COLUMNS,
    DIFFERENCE_METRICS,
    LABELS,
    NOT_MEASURED,
    OWN_METRICS,
    TIME_METRICS,
    cell,
    fallback_lines,
    fmt_value,
    level_table,
    metric_table,
    metrics_csv,
    noninferior,
    noninferiority_table,
    noninferiority_table_note,
)
from fconcepts.conditions import CONDITIONS, EXPLORATION, GROUPS, group, uses_source
from fconcepts.errors import require
from fconcepts.experiments import ProtocolConfig
from fconcepts.io import atomic_write_text
from fconcepts.metrics import FINAL_EPISODES, JUMPSTART_EPISODES, PAPER_LEVELS, SMOOTHING, Metric
from fconcepts.transfer_metrics import (
    MARGINS,
    NONINFERIORITY_CONFIDENCE,
    PLANNED,
    TOTAL_TIME_LEVELS,
    YARDSTICK,
    transfer_metrics,
)

__all__ = ["BASELINE", "CSV_COLUMNS", "DIFFERENCE_METRICS", "LABELS", "NOT_MEASURED",
           "OWN_METRICS", "TIME_METRICS", "PooledResult", "case_metrics", "cell",
           "fallback_lines", "fmt_value", "level_table", "metric_table", "metrics_csv",
           "noninferior", "noninferiority_table", "noninferiority_table_note", "pool",
           "source_steps", "summary_lines", "with_baseline", "write_combined",
           "write_compare"]

def case_metrics(result, n_resamples: int = 1000) -> list[Metric]:
    """The metrics of every condition of a finished case (``reproduce.CaseResult``)."""
    data = result.data
    returns = {c: d["returns"] for c, d in data.items()}
    advice = {c: (d["advised"].sum(axis=1), d["advised_optimal"].sum(axis=1))
              for c, d in data.items() if d["advised"].sum() > 0}
    greedy = {c: (d["greedy_return"][:, 0], d["greedy_success"][:, 0])
              for c, d in data.items() if "greedy_return" in d}
    lengths = {c: d["lengths"] for c, d in data.items()}
    return transfer_metrics(result.config.spec.name, returns, advice, greedy, baseline=BASELINE,
                            n_resamples=n_resamples, seed=result.config.seeds.bootstrap(),
                            lengths=lengths, source_steps=source_steps(result.source),
                            uses_source=_uses_source, controls=EXPLORATION,
                            groups=getattr(result, "groups", None))


@dataclass
class PooledResult:
    """Several finished cases that differ only in their source, pooled run by run: the runs
    of source j are a group of the nested resampling (sources, then runs within each)."""

    config: ProtocolConfig  # the first source's protocol
    data: dict[str, dict[str, np.ndarray]]  # the sources' runs, one after the other
    folder: Path
    seconds: float
    groups: np.ndarray  # the source of each run
    source_seeds: tuple[int | None, ...]
    source: SimpleNamespace  # ``steps``: the sources' mean training steps
    success_rule: str = ""
    not_applicable: dict[str, str] = field(default_factory=dict)  # n/a conditions: why


def pool(results: list, folder: Path) -> PooledResult:
    """Pool the results of one protocol run with several sources (``compare --sources``)."""
    require(len(results) >= 2, "pooling needs at least two sources")
    first = results[0]
    for r in results[1:]:
        require(list(r.data) == list(first.data) and r.config.runs == first.config.runs,
                "pooled sources must run the same conditions and runs")
    data = {c: {f: np.concatenate([r.data[c][f] for r in results])
                for f in first.data[c]} for c in first.data}
    steps = [source_steps(r.source) for r in results]
    mean_steps = None if any(s is None for s in steps) else float(np.mean(steps))
    return PooledResult(first.config, data, Path(folder), sum(r.seconds for r in results),
                        np.repeat(np.arange(len(results)), first.config.runs),
                        tuple(r.config.source_seed for r in results),
                        SimpleNamespace(steps=mean_steps), first.success_rule,
                        dict(first.not_applicable))


def _uses_source(name: str) -> bool:
    return uses_source(name) if name in CONDITIONS else True  # a user's condition: assume so


def source_steps(source) -> float | None:
    """The source's training steps (Taylor and Stone's total time counts them), when known."""
    steps = getattr(source, "steps", None)
    return None if steps is None else float(steps)


def with_baseline(cfg: ProtocolConfig) -> tuple[ProtocolConfig, bool]:
    """``cfg`` with :data:`BASELINE` first among its conditions when it is missing (every
    difference ``compare`` reports is measured against it, in the same paired runs); and
    whether it was added."""
    if BASELINE in cfg.conditions:
        return cfg, False
    return cfg.with_(conditions=(BASELINE, *cfg.conditions)), True


def write_compare(result, n_resamples: int = 1000, figures: bool = True) -> list[Metric]:
    """Write ``metrics.csv``, ``compare.md`` (and the ``curves_all*`` figures) for one case
(or for the sources of :func:`pool`, pooled)."""
    folder = result.folder
    rows = case_metrics(result, n_resamples)
    atomic_write_text(folder / "metrics.csv", metrics_csv(rows))
    conditions = list(result.data)
    if figures:
        from fconcepts import figures as figs
    fig = figs.compare_figures(result) if figures else []
    cfg = result.config
    chosen = [f"- Chosen by looking at results: {c}." for c in cfg.chosen_lines()]
    exploration = [c for c in EXPLORATION if c in conditions]
    pooled = getattr(result, "groups", None) is not None
    runs_line = (f"{cfg.runs} paired runs x {cfg.episodes} episodes per condition; "
                 f"{cfg.seeds_line()}.")
    if pooled:
        seeds = ", ".join("spawned from the root" if s is None else str(s)
                          for s in result.source_seeds)
        runs_line = (f"Pooled over {len(result.source_seeds)} sources (source seeds {seeds}), "
                     f"each with the same {cfg.runs} paired runs x {cfg.episodes} episodes "
                     f"per condition; {cfg.seeds_line()} for the first. Every interval is a "
                     "nested bootstrap: sources with replacement, then runs within each drawn "
                     "source, so it covers the spread between sources; the per-source tables "
                     "are in the sources' own folders.")
    lines = [
        f"# {cfg.spec.name}: conditions compared", "",
        runs_line +
        " Run k of every condition shares its seed, so every difference is paired run by run."
        f" Each cell: value [95 % interval] (p-value, Holm-corrected over the table's "
        "conditions); all intervals of the page come from one bootstrap resampling of the "
        f"runs ({n_resamples} resamples): "
        + ("nested percentile intervals, and bootstrap tests." if pooled else
           "BCa where it is defined, the percentile interval where it is not (marked \u2020 "
           "and listed)."), "",
        f"- Planned comparisons: {PLANNED}.",
        *chosen, "",
        *([] if BASELINE in conditions else [
            f"`{BASELINE}` did not run in these paired runs: the differences against it are "
            "not measured and no p-value is given.", ""]),
        "## Differences to `none`", "",
        *metric_table(rows, conditions, DIFFERENCE_METRICS), "",
        *fallback_lines(rows), *_not_applicable_lines(result), "",
        f"## Not worse than `none`? (non-inferiority, one-sided "
        f"{NONINFERIORITY_CONFIDENCE:.0%})", "",
        noninferiority_table_note() + " The margins were fixed before any run ("
        + ", ".join(f"{LABELS[m]} {v:g}" for m, v in MARGINS.items()) + ").", "",
        *noninferiority_table(rows, conditions), "",
        "## Times to x % of max", "",
        "Levels are `R0 + x (Rmax - R0)` of `none`'s run-mean curve (SPEC 8). *Curve*: the "
        "single-curve figure, the first episode where the run-mean curve reaches the level "
        "(its interval: percentile of the same figure, levels recomputed in each resample, "
        "widened to the point where the figure is unstable). *Runs (KM)*: the Kaplan-Meier "
        f"median of each run's first episode whose {SMOOTHING}-episode moving mean reaches the "
        "level, runs that never do censored (their count in `metrics.csv`, "
        "`time_to_x_runs_censored`); *diff*: its difference to `none`'s. *Total time* "
        "(Taylor and Stone): the steps until a run reaches the level, plus the source's "
        "training steps for every condition that uses the source. All levels "
        f"({', '.join(str(int(v * 100)) for v in PAPER_LEVELS)}; total time "
        f"{', '.join(str(int(v * 100)) for v in TOTAL_TIME_LEVELS)}) in `metrics.csv`.", "",
        *metric_table(rows, conditions, TIME_METRICS), "",
        *_exploration_section(rows, conditions, exploration),
        "## Each condition's own figures", "",
        *metric_table(rows, conditions, OWN_METRICS), "",
        f"- jumpstart: mean return over episodes 1-{JUMPSTART_EPISODES} minus `none`'s, run by "
        "run; P(jumpstart > none): the share of paired runs in which the condition's first "
        "episodes beat `none`'s (ties count 1/2), the probability of improvement; total "
        "reward gain: the difference of the summed returns (area under the curve); final "
        f"performance: the mean return of the last {FINAL_EPISODES} episodes (the curves "
        "need not have converged, so it is no asymptote); "
        f"final greedy: {cfg.greedy_episodes} roll-outs of each run's final greedy policy "
        "(argmax of the target's own Q, no advice), its mean return and success rate (success: "
        f"{_success_rule(result)}); advice quality: the share of advised steps whose advised "
        "best action is optimal (value iteration on the world, for measurement only), tested "
        f"against `shuffled`; `{YARDSTICK}`'s ratio: the mean paired jumpstart over that of "
        "the same advice given the true state (the identification gap). `metrics.csv` also "
        "has the transfer ratio and every difference's own row.",
        "- Tests: differences of per-run means use the paired t-test (run k of every "
        "condition shares its seed; per-run means over many episodes and hundreds of runs "
        "are close to normal); times use the paired bootstrap z-test (the difference over its "
        "bootstrap standard error; the resamples' tail count where a time is never reached, "
        "whose resolution is 1 / resamples); p-values below 1e-10 are "
        "printed as \"< 1e-10\". The effect sizes are the differences themselves, in the "
        "case's return units, and the probability of improvement.", "",
        "## Advice quality per level (share optimal, advised steps)", "", *level_table(result),
        "", "## Conditions", "",
    ]
    for g in GROUPS:
        members = [c for c in conditions if _group(c) == g]
        if members:
            lines.append(f"- **{g}**:")
        for c in members:
            cond = CONDITIONS.get(c)
            what = cond.description if cond is not None else "a user's condition"
            tag = f" **(needs {cond.knows})**" if cond and cond.uses_mapping else ""
            lines.append(f"  - `{c}`: {what}{tag}.")
    for c, why in result.not_applicable.items():
        lines.append(f"  - `{c}`: n/a here: {why}.")
    if fig:
        lines += ["", *[f"![{p.stem}]({p.name})" for p in fig]]
    atomic_write_text(folder / "compare.md", "\n".join(lines) + "\n")
    return rows


def _not_applicable_lines(result) -> list[str]:
    """The conditions asked for that cannot run on this case, and why (no row above)."""
    na = result.not_applicable
    text = "; ".join(f"`{c}`: {why}" for c, why in na.items())
    return ["", f"n/a on this case (not run): {text}."] if na else []


def _group(name: str) -> str:
    return group(name) if name in CONDITIONS else "mapping-free"


def _success_rule(result) -> str:
    """What the case counts as success (its world's predicate), in words."""
    return getattr(result, "success_rule", "") or "any terminal state"


def _exploration_section(rows: list[Metric], conditions: list[str],
                         exploration: list[str]) -> list[str]:
    """Each condition against the exploration-only controls that ran."""
    if not exploration:
        return []
    metrics = tuple(f"{m}_vs_{c}" for c in exploration for m in ("jumpstart", "total_reward"))
    for c in exploration:
        LABELS.setdefault(f"jumpstart_vs_{c}", f"jumpstart - `{c}`'s")
        LABELS.setdefault(f"total_reward_vs_{c}", f"total reward - `{c}`'s")
    others = [c for c in conditions if c != BASELINE and c not in exploration]
    return ["## Beyond a change of exploration", "",
            "The exploration-only controls change how the target explores and read nothing of "
            "the source. A condition whose difference to them is above 0 gains more than any "
            "of these changes of exploration gives (paired, 95 % intervals, Holm).", "",
            *metric_table(rows, others, metrics), ""]


def write_combined(out: Path, rows: list[Metric], cases: list[str]) -> None:
    """``metrics.csv`` and a short ``compare.md`` index over several cases."""
    atomic_write_text(Path(out) / "metrics.csv", metrics_csv(rows))
    lines = ["# Conditions compared", ""]
    for case in cases:
        case_rows = [r for r in rows if r.case == case]
        conds = list(dict.fromkeys(r.condition for r in case_rows))
        lines += [f"## {case}", "", *metric_table(case_rows, conds), "",
                  f"Details: [{case}/compare.md]({case}/compare.md)", ""]
    atomic_write_text(Path(out) / "compare.md", "\n".join(lines))


def summary_lines(rows: list[Metric]) -> list[str]:
    """One line per case and condition: jumpstart with its interval."""
    out = []
    for r in rows:
        if r.metric == "jumpstart" and r.condition != BASELINE and not r.measured:
            out.append(f"{r.case:10s} {r.condition:13s} jumpstart {NOT_MEASURED}: "
                       f"`{BASELINE}` did not run in these paired runs")
        elif r.metric == "jumpstart" and r.condition != BASELINE:
            verdict = "above" if r.ci_low > 0 else "below" if r.ci_high < 0 else "not apart from"
            out.append(f"{r.case:10s} {r.condition:13s} jumpstart {r.value:+9.1f} "
                       f"[{r.ci_low:+.1f}, {r.ci_high:+.1f}]: {verdict} none")
    return out
