"""``fconcepts compare``: every condition on a case study, with the field's transfer metrics.

Runs the protocol of :mod:`fconcepts.reproduce` with the chosen conditions (resumable, paired
runs), then writes into the case's folder ``metrics.csv`` (columns ``case, condition, metric,
value, ci_low, ci_high, p_value``), ``compare.md`` (the metric table, advice quality per level,
what each condition is) and ``curves_all.png`` (all conditions' learning curves).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from fconcepts.conditions import CONDITIONS
from fconcepts.experiments import ProtocolConfig
from fconcepts.io import atomic_write_text
from fconcepts.metrics import PAPER_LEVELS, Metric, transfer_metrics

BASELINE = "none"  # the condition every difference is measured against
NOT_MEASURED = "not measured"
CSV_COLUMNS = ("case", "condition", "metric", "value", "ci_low", "ci_high", "p_value")
TABLE_METRICS = ("jumpstart", "asymptotic", "total_reward", "transfer_ratio", "time_to_50",
                 "time_to_90", "final_greedy", "advice_quality")


def case_metrics(result, n_resamples: int = 1000) -> list[Metric]:
    """The metrics of every condition of a finished case (``reproduce.CaseResult``)."""
    data = result.data
    returns = {c: d["returns"] for c, d in data.items()}
    advice = {c: (d["advised"].sum(axis=1), d["advised_optimal"].sum(axis=1))
              for c, d in data.items() if d["advised"].sum() > 0}
    greedy = {c: (d["greedy_return"][:, 0], d["greedy_success"][:, 0])
              for c, d in data.items() if "greedy_return" in d}
    return transfer_metrics(result.config.spec.name, returns, advice, greedy, baseline=BASELINE,
                            n_resamples=n_resamples, seed=result.config.seeds.bootstrap())


def with_baseline(cfg: ProtocolConfig) -> tuple[ProtocolConfig, bool]:
    """``cfg`` with :data:`BASELINE` first among its conditions when it is missing (every
    difference ``compare`` reports is measured against it, in the same paired runs); and
    whether it was added."""
    if BASELINE in cfg.conditions:
        return cfg, False
    return cfg.with_(conditions=(BASELINE, *cfg.conditions)), True


def metrics_csv(rows: list[Metric]) -> str:
    """The rows as CSV text with the columns of :data:`CSV_COLUMNS`."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:  # a metric not measured: empty cells, never 0
        w.writerow([r.case, r.condition, r.metric,
                    *("" if v is None else repr(v) for v in (r.value, r.ci_low, r.ci_high,
                                                             r.p_value))])
    return buf.getvalue()


def _cell(r: Metric | None) -> str:
    if r is None:
        return "-"
    if not r.measured:
        return NOT_MEASURED
    fmt = ".3f" if r.metric in ("transfer_ratio", "advice_quality") else ".1f"
    if r.metric.startswith("time_to"):
        fmt = ".0f"
    p = "" if r.p_value is None else f" (p {r.p_value:.2g})"
    return f"{r.value:{fmt}} [{r.ci_low:{fmt}}, {r.ci_high:{fmt}}]{p}"


def metric_table(rows: list[Metric], conditions: list[str]) -> list[str]:
    """Markdown: one row per condition, the main metrics as columns."""
    by = {(r.condition, r.metric): r for r in rows}
    lines = ["| condition | " + " | ".join(TABLE_METRICS) + " |",
             "|---" * (len(TABLE_METRICS) + 1) + "|"]
    for c in conditions:
        lines.append(f"| `{c}` | " + " | ".join(_cell(by.get((c, m))) for m in TABLE_METRICS)
                     + " |")
    return lines


def level_table(result) -> list[str]:
    """Advice quality per hierarchy level, for the conditions that use the hierarchy."""
    lines = []
    for c, d in result.data.items():
        adv = d["level_advised"].sum(axis=0)
        if adv.sum() == 0:
            continue
        good = d["level_optimal"].sum(axis=0)
        if not lines:
            lines = ["| condition | " + " | ".join(f"L{lv}" for lv in range(1, adv.size))
                     + " |", "|---" * adv.size + "|"]
        cells = [f"{good[lv] / adv[lv]:.2f} ({adv[lv]})" if adv[lv] else "-"
                 for lv in range(1, adv.size)]
        lines.append(f"| `{c}` | " + " | ".join(cells) + " |")
    return lines


def write_compare(result, n_resamples: int = 1000, figures: bool = True) -> list[Metric]:
    """Write ``metrics.csv``, ``compare.md`` (and ``curves_all.png``) for one case."""
    folder = result.folder
    rows = case_metrics(result, n_resamples)
    atomic_write_text(folder / "metrics.csv", metrics_csv(rows))
    conditions = list(result.data)
    if figures:
        from fconcepts import figures as figs
    fig = figs.compare_figures(result) if figures else []
    cfg = result.config
    chosen = [f"- Chosen by looking at results: {c}." for c in cfg.chosen_lines()]
    lines = [
        f"# {cfg.spec.name}: conditions compared", "",
        f"{cfg.runs} paired runs x {cfg.episodes} episodes per condition; {cfg.seeds_line()}."
        " Each cell: value [bootstrap 95 % CI over runs] (p-value against `none`; for "
        "advice_quality against `shuffled`).", "",
        *chosen, *([""] if chosen else []),
        *metric_table(rows, conditions), "",
        *([] if BASELINE in conditions else [
            f"`{BASELINE}` did not run in these paired runs: the metrics against it "
            "(jumpstart, transfer_ratio, time_to_x) are not measured and no p-value is "
            "given.", ""]),
        "- jumpstart: mean return over episodes 1-10 minus `none`'s, run by run; asymptotic: "
        "mean return of the last 50 episodes; total_reward: mean summed return (area under "
        "the curve); transfer_ratio: (A - A_none) / A_none, areas above the floor of `none`'s "
        "run-mean curve; time_to_x: the SPEC 8 single-curve episodes to x % of max (0 = never; "
        f"all levels {', '.join(str(int(v * 100)) for v in PAPER_LEVELS)} in `metrics.csv`); "
        f"final_greedy: mean return of {cfg.greedy_episodes} roll-outs of each run's final "
        "greedy policy (argmax of the target's own Q, no advice; `final_greedy_success` in "
        "`metrics.csv`); "
        "advice_quality: share of advised steps whose advised best action is optimal (value "
        "iteration on the world, for measurement only).",
        "- Tests: per-run means (jumpstart, asymptotic, total reward, transfer ratio) use the "
        "paired t-test, since run k of every condition shares its seed and the per-run means "
        "of many episodes over hundreds of runs are close to normal; the curve figures use a "
        "paired bootstrap (the same resampled runs for both conditions), two-sided.", "",
        "## Advice quality per level (share optimal, advised steps)", "", *level_table(result),
        "", "## Conditions", "",
    ]
    for c in conditions:
        cond = CONDITIONS[c]
        tag = " **(needs the true state mapping)**" if cond.uses_mapping else ""
        lines.append(f"- `{c}`: {cond.description}{tag}.")
    if fig:
        lines += ["", *[f"![{p.stem}]({p.name})" for p in fig]]
    atomic_write_text(folder / "compare.md", "\n".join(lines) + "\n")
    return rows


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
