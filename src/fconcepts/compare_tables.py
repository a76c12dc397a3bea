"""The tables of ``fconcepts compare`` (:mod:`fconcepts.compare`): which metrics each shows and
how they are labelled, ``metrics.csv``'s columns, a number and a cell as printed (value,
interval, Holm's p, the interval method's fall-back), the non-inferiority table and the advice
quality per level.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from fconcepts import statistics as st
from fconcepts.metrics import FINAL_EPISODES, Metric
from fconcepts.transfer_metrics import MARGINS, NONINFERIORITY_CONFIDENCE, YARDSTICK

BASELINE = "none"  # the condition every difference is measured against
NOT_MEASURED = "not measured"
CSV_COLUMNS = ("case", "condition", "metric", "value", "ci_low", "ci_high", "p_value", "p_holm",
               "ci_method")
#: The main table: paired differences to ``none`` (effect sizes with their intervals).
DIFFERENCE_METRICS = ("jumpstart", "jumpstart_improvement", "total_reward_gain",
                      "final_performance_diff", "final_greedy_success_diff", "jumpstart_ratio")
TIME_METRICS = ("time_to_50", "time_to_50_runs", "time_to_50_runs_diff", "time_to_90",
                "time_to_90_runs", "time_to_90_runs_diff", "total_time_90_diff")
OWN_METRICS = ("final_performance", "total_reward", "final_greedy", "final_greedy_success",
               "advice_quality")
LABELS = {
    "jumpstart": "jumpstart", "jumpstart_improvement": "P(jumpstart > none)",
    "total_reward_gain": "total reward gain", "final_performance_diff": "final perf. diff",
    "final_greedy_success_diff": "greedy success diff",
    "jumpstart_ratio": f"jumpstart / `{YARDSTICK}`'s",
    "time_to_50": "50 %: curve", "time_to_50_runs": "50 %: runs (KM)",
    "time_to_50_runs_diff": "50 %: runs diff", "time_to_90": "90 %: curve",
    "time_to_90_runs": "90 %: runs (KM)", "time_to_90_runs_diff": "90 %: runs diff",
    "total_time_90_diff": "total time to 90 %: diff (steps)",
    "final_performance": f"final perf. (last {FINAL_EPISODES})", "total_reward": "total reward",
    "final_greedy": "final greedy return", "final_greedy_success": "final greedy success",
    "advice_quality": "advice quality",
}
_AGAINST_BASELINE = (*DIFFERENCE_METRICS, *(m for m in TIME_METRICS if m.endswith("diff")))
_FRACTIONS = ("transfer_ratio", "advice_quality", "jumpstart_improvement", "jumpstart_ratio",
              "final_greedy_success", "final_greedy_success_diff")



def metrics_csv(rows: list[Metric]) -> str:
    """The rows as CSV text with the columns of :data:`CSV_COLUMNS` (a time never reached:
    ``inf``; a metric not measured: empty cells, never 0)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:  # numpy scalars as Python numbers: repr(np.float64(x)) is "np.float64(x)"
        w.writerow([r.case, r.condition, r.metric,
                    *("" if v is None else repr(v.item() if isinstance(v, np.generic) else v)
                      for v in (r.value, r.ci_low, r.ci_high, r.p_value, r.p_holm)),
                    r.ci_method])
    return buf.getvalue()


def fmt_value(v: float | None, metric: str) -> str:
    """One number as the tables print it ("not reached" for a time never reached)."""
    if v is None:
        return "-"
    if math.isnan(v):
        return "undefined"
    if math.isinf(v):
        if metric.endswith("_diff") or "_vs_" in metric:
            return "-inf" if v < 0 else "+inf"
        return "not reached"
    if metric in _FRACTIONS:
        return f"{v:+.3f}" if metric.endswith("_diff") else f"{v:.3f}"
    if "time" in metric:
        return f"{v:+.0f}" if metric.endswith("_diff") else f"{v:.0f}"
    signed = metric in ("jumpstart", "total_reward_gain") or metric.endswith("_diff") \
        or "_vs_" in metric
    return f"{v:+.1f}" if signed else f"{v:.1f}"


def cell(r: Metric | None) -> str:
    """A table cell: value [95 % interval] and the Holm-corrected p-value, if any."""
    if r is None:
        return "-"
    if not r.measured:
        return NOT_MEASURED
    if r.condition == BASELINE and r.metric in _AGAINST_BASELINE:
        return "\u2014"  # the baseline against itself
    text = fmt_value(r.value, r.metric)
    if r.ci_low is not None:
        text += f" [{fmt_value(r.ci_low, r.metric)}, {fmt_value(r.ci_high, r.metric)}]"
    if r.p_holm is not None:
        text += f" (p {st.format_p(r.p_holm)})"
    if _fell_back(r):
        text += "\u2020"  # BCa undefined: the percentile interval (listed under the table)
    return text


def metric_table(rows: list[Metric], conditions: list[str],
                 metrics: tuple[str, ...] = DIFFERENCE_METRICS) -> list[str]:
    """Markdown: one row per condition, ``metrics`` as columns (those that no row has are
    left out)."""
    by = {(r.condition, r.metric): r for r in rows}
    present = [m for m in metrics if any((c, m) in by for c in conditions)]
    lines = ["| condition | " + " | ".join(LABELS.get(m, m) for m in present) + " |",
             "|---" * (len(present) + 1) + "|"]
    for c in conditions:
        lines.append(f"| `{c}` | " + " | ".join(cell(by.get((c, m))) for m in present) + " |")
    return lines


def noninferiority_table_note() -> str:
    return ("A condition is non-inferior when the test of H0: difference <= -margin rejects "
            f"at {1 - NONINFERIORITY_CONFIDENCE:.0%} after Holm's correction over the "
            "table's conditions (p shown: Holm's); the one-sided "
            f"{NONINFERIORITY_CONFIDENCE:.0%} lower bound of the paired difference is shown "
            "per comparison (above -margin exactly when the uncorrected p is below "
            f"{1 - NONINFERIORITY_CONFIDENCE:.2f}).")


def noninferior(r: Metric) -> bool:
    """The verdict of a ``*_noninferior`` row: Holm's p below the test's level."""
    return r.p_holm is not None and r.p_holm < 1 - NONINFERIORITY_CONFIDENCE


def noninferiority_table(rows: list[Metric], conditions: list[str]) -> list[str]:
    """Markdown: per condition and margin, the one-sided bound and the verdict."""
    by = {(r.condition, r.metric): r for r in rows}
    metrics = [m for m in MARGINS if any((c, f"{m}_noninferior") in by for c in conditions)]
    if not metrics:
        return []
    head = " | ".join(f"{LABELS[m]}: bound (margin -{MARGINS[m]:g})" for m in metrics)
    lines = [f"| condition | {head} |", "|---" * (len(metrics) + 1) + "|"]
    for c in conditions:
        if c == BASELINE:
            continue
        cells = []
        for m in metrics:
            r = by.get((c, f"{m}_noninferior"))
            if r is None or not r.measured:
                cells.append("-" if r is None else NOT_MEASURED)
                continue
            verdict = "**non-inferior**" if noninferior(r) else "not shown"
            cells.append(f"{fmt_value(r.value, m + '_diff')}: {verdict} "
                         f"(p {st.format_p(r.p_holm)})")
        lines.append(f"| `{c}` | " + " | ".join(cells) + " |")
    return lines


def _fell_back(r: Metric) -> bool:
    """Whether BCa was asked for and could not be used (times use the percentile interval by
    design, the pooled tables the nested one)."""
    return "time" not in r.metric and ("BCa undefined" in r.ci_method
                                       or "resamples undefined" in r.ci_method)


def fallback_lines(rows: list[Metric]) -> list[str]:
    """The intervals that are not BCa although BCa was asked for, and why."""
    out = [f"`{r.condition}` {r.metric}: {r.ci_method}" for r in rows
           if _fell_back(r) and r.condition != BASELINE]
    if not out:
        return []
    return ["\u2020 BCa undefined, the percentile interval instead: " + "; ".join(out) + "."]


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
