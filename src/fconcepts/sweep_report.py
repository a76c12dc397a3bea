"""The outputs of a sweep (:mod:`fconcepts.sweep`), reduced from its stored cells: one tidy
``metrics.csv`` for the whole sweep (the swept keys as columns, then condition, metric,
value, ci_low, ci_high, p_value, p_holm, ci_method: the transfer metrics of
:func:`fconcepts.compare.case_metrics` on each setting's paired runs), ``summary.md``, and a
figure of each headline metric against each swept parameter, with the intervals.

Redone from the cell files on every invocation, so this module is not part of the code
digest (a new reduction applies to stored cells without recomputing them).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from fconcepts.io import atomic_write_text

#: The columns after the swept keys.
COLUMNS = ("condition", "metric", "value", "ci_low", "ci_high", "p_value", "p_holm",
           "ci_method")
#: The metrics drawn against each swept parameter (those a setting has).
FIGURE_METRICS = ("jumpstart", "total_reward_gain", "final_performance_diff")


def cell_text(v: Any) -> str:
    """A swept value as a CSV cell: numbers by ``repr``, lists as JSON, strings as they are."""
    if isinstance(v, tuple | list):
        return json.dumps([float(x) if isinstance(x, float) else x for x in v])
    if isinstance(v, float):
        return repr(v)
    return str(v)


def setting_metrics(setting, data: dict, source: dict | None, resamples: int) -> list:
    """The metrics of one setting's runs (:func:`fconcepts.compare.case_metrics`)."""
    from fconcepts.compare import case_metrics

    steps = None if source is None else source["steps"]
    result = SimpleNamespace(config=setting.config, data=data, groups=None,
                             source=SimpleNamespace(steps=steps))
    return case_metrics(result, n_resamples=resamples)


def metrics_rows(sweep, gathered: list) -> list[tuple[dict, Any]]:
    """(swept values, Metric) of every setting, in the sweep's order."""
    rows = []
    for setting, data, source in gathered:
        for m in setting_metrics(setting, data, source, sweep.options["resamples"]):
            rows.append((setting.swept, m))
    return rows


def metrics_csv(sweep, rows: list[tuple[dict, Any]]) -> str:
    """``metrics.csv`` text: a key a setting does not sweep is an empty cell."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*sweep.swept_keys, *COLUMNS])
    for swept, r in rows:
        w.writerow([*("" if k not in swept else cell_text(swept[k]) for k in sweep.swept_keys),
                    r.condition, r.metric,
                    *("" if v is None else repr(v) for v in (r.value, r.ci_low, r.ci_high,
                                                             r.p_value, r.p_holm)),
                    r.ci_method])
    return buf.getvalue()


def summary_md(sweep, rows: list[tuple[dict, Any]], gathered: list, cells: list) -> str:
    """``summary.md``: what ran, and the jumpstart and total reward gain of each setting."""
    from fconcepts.compare import cell

    runs = sum(len(c.runs) for c in cells)
    lines = ["# Sweep summary", "",
             f"{len(sweep.settings)} settings ({', '.join(sweep.swept_keys)} swept), "
             f"{len(cells)} cells, {runs} condition-runs. Each setting runs the conditions "
             "on the same paired runs; differences are to `none`, with paired bootstrap 95 % "
             f"intervals ({sweep.options['resamples']} resamples) and Holm-corrected p-values "
             "(`docs/statistics.md`). Every number: `metrics.csv`.", ""]
    by = {}
    for swept, r in rows:
        by[(json.dumps(swept, sort_keys=True, default=str), r.condition, r.metric)] = r
    conds = [c for c in sweep.settings[0].config.conditions if c != "none"] \
        if sweep.settings else []
    metrics = ("jumpstart", "total_reward_gain")
    head = [*sweep.swept_keys, "source concepts (level 1)",
            *(f"`{c}` {m}" for c in conds for m in metrics)]
    lines += ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for setting, _, source in gathered:
        sid = json.dumps(setting.swept, sort_keys=True, default=str)
        level1 = "-" if not source or not source["concepts"] else str(source["concepts"][0])
        vals = [cell_text(setting.swept[k]) if k in setting.swept else "" for k in
                sweep.swept_keys]
        vals.append(level1)
        vals += [cell(by.get((sid, c, m))) for c in conds for m in metrics]
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


def plot_metric(rows: list[tuple[dict, Any]], key: str, metric: str, ax=None):
    """``metric`` against the swept ``key``: one line per condition and combination of the
    other swept keys, each point with its 95 % interval. Returns the axes."""
    from fconcepts.plots import _axes

    ax = _axes(ax, 4.5, 3.0)
    series: dict[str, list] = {}
    values: list = []
    for swept, r in rows:
        if r.metric != metric or key not in swept or r.value is None:
            continue
        if r.condition == "none" and metric.endswith(("_diff", "_gain")) or \
                (r.condition == "none" and metric == "jumpstart"):
            continue
        x = cell_text(swept[key])
        if x not in values:
            values.append(x)
        rest = ", ".join(f"{k}={cell_text(v)}" for k, v in swept.items() if k != key)
        series.setdefault(f"{r.condition}" + (f" ({rest})" if rest else ""), []).append(
            (x, r.value, r.ci_low, r.ci_high))
    pos = {x: i for i, x in enumerate(values)}
    for j, (label, pts) in enumerate(series.items()):
        shift = (j - (len(series) - 1) / 2) * 0.06
        xs = np.array([pos[p[0]] + shift for p in pts])
        ys = np.array([p[1] for p in pts], float)
        lo = np.array([p[1] if p[2] is None else p[2] for p in pts], float)
        hi = np.array([p[1] if p[3] is None else p[3] for p in pts], float)
        ok = np.isfinite(ys)
        with np.errstate(invalid="ignore"):  # a time never reached: no bar
            err = np.vstack([ys - lo, hi - ys])
        err = np.where(np.isfinite(err), err, 0.0)
        ax.errorbar(xs[ok], ys[ok], yerr=err[:, ok], marker="o", ms=3, capsize=2, lw=1,
                    label=label)
    ax.set_xticks(range(len(values)), values, rotation=20 if len(values) > 3 else 0)
    ax.set_xlabel(key)
    ax.set_ylabel(metric.replace("_", " "))
    if series:
        ax.legend(fontsize=6, loc="best")
    return ax


def write_figures(sweep, rows: list[tuple[dict, Any]], folder: Path) -> list[Path]:
    """A figure (PNG and PDF) of each of :data:`FIGURE_METRICS` against each swept key."""
    from fconcepts.plots import save

    present = {r.metric for _, r in rows}
    out = []
    # every swept key, ``case`` when the sweep has several (one case: nothing to compare)
    keys = [k for k in sweep.swept_keys if k != "case" or len({s.case for s in sweep.settings})
            > 1]
    for key in keys:
        for metric in FIGURE_METRICS:
            if metric in present:
                ax = plot_metric(rows, key, metric)
                out.append(save(ax, folder / "figures" / f"{metric}_vs_{key}.png"))
    return out


def write_outputs(sweep, store, cells) -> None:
    """``metrics.csv``, ``summary.md`` and the figures of a finished sweep."""
    from fconcepts.sweep_run import gather

    gathered = gather(sweep, store, cells)
    rows = metrics_rows(sweep, gathered)
    atomic_write_text(store.folder / "metrics.csv", metrics_csv(sweep, rows))
    atomic_write_text(store.folder / "summary.md", summary_md(sweep, rows, gathered, cells))
    if sweep.options["figures"]:
        (store.folder / "figures").mkdir(exist_ok=True)
        write_figures(sweep, rows, Path(store.folder))
