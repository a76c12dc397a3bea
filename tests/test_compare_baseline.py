"""Only measured differences (issue 12, part 5): a metric against ``none`` exists only when
``none`` ran in the same paired runs. The metric layer marks the others "not measured" (no
value, never 0), ``compare`` adds ``none`` when it is missing and says so, and the reproduce
report shows what it could not measure instead of measuring against another condition."""

import csv
import io

import numpy as np
import pytest

from fconcepts.cli import main
from fconcepts.compare import metric_table, metrics_csv, summary_lines, with_baseline
from fconcepts.errors import InputError
from fconcepts.experiments import ProtocolConfig
from fconcepts.transfer_metrics import baseline_metrics, transfer_metrics

TINY = ["--runs", "2", "--episodes", "5", "--source-episodes", "300", "--no-figures",
        "--jobs", "1", "--resamples", "50"]


def returns():
    e = np.arange(12, dtype=float)
    none = np.stack([e, e + 2])
    return {"none": none, "cond": none + 3, "other": none - 1}


def test_without_the_baseline_its_metrics_are_not_measured_never_zero():
    both = {(r.condition, r.metric): r for r in transfer_metrics("toy", returns(),
                                                                  n_resamples=100)}
    alone = {k: v for k, v in returns().items() if k != "none"}
    rows = transfer_metrics("toy", alone, n_resamples=100)
    by = {(r.condition, r.metric): r for r in rows}
    assert {c for c, _ in by} == {"cond", "other"}
    against = baseline_metrics()
    assert against[:7] == ("jumpstart", "jumpstart_improvement", "jumpstart_ratio",
                           "final_performance_diff", "final_performance_noninferior",
                           "total_reward_gain", "transfer_ratio")
    assert {"time_to_40", "time_to_90_runs", "time_to_90_runs_censored",
            "time_to_50_runs_diff"} <= set(against)
    for c in ("cond", "other"):
        for m in against:
            if (c, m) not in by:  # greedy, total time and yardstick rows: not asked for
                continue
            r = by[(c, m)]
            assert not r.measured
            assert (r.value, r.ci_low, r.ci_high, r.p_value) == (None,) * 4
        for m in ("final_performance", "total_reward"):  # its own figures: measured, no test
            r = by[(c, m)]
            assert r.measured and r.p_value is None
            assert (r.value, r.ci_low, r.ci_high) == (both[(c, m)].value, both[(c, m)].ci_low,
                                                      both[(c, m)].ci_high)
    # the same rows in the same order as with the baseline, so tables line up
    assert [(r.condition, r.metric) for r in rows] == \
        [(r.condition, r.metric) for r in transfer_metrics("toy", returns(), n_resamples=100)
         if r.condition != "none"]


def test_not_measured_is_empty_in_the_csv_and_said_in_tables_and_summaries():
    alone = {k: v for k, v in returns().items() if k != "none"}
    rows = transfer_metrics("toy", alone, n_resamples=100)
    table = {(r["condition"], r["metric"]): r for r in csv.DictReader(io.StringIO(
        metrics_csv(rows)))}
    jump = table[("cond", "jumpstart")]
    assert (jump["value"], jump["ci_low"], jump["ci_high"], jump["p_value"]) == ("", "", "", "")
    assert float(table[("cond", "total_reward")]["value"]) == pytest.approx(114.0)
    assert "not measured" in "\n".join(metric_table(rows, ["cond", "other"]))
    summary = summary_lines(rows)
    assert len(summary) == 2 and all("jumpstart not measured" in s for s in summary)
    assert not any("+0.0" in s or "not apart" in s for s in summary)


def test_runs_that_are_not_paired_are_refused():
    r = returns()
    r["cond"] = r["cond"][:1]
    with pytest.raises(InputError, match="paired runs"):
        transfer_metrics("toy", r, n_resamples=50)


def test_with_baseline_adds_none_first_once():
    cfg = ProtocolConfig(case="gridworld", conditions=("hierarchy",))
    added, was = with_baseline(cfg)
    assert was and added.conditions == ("none", "hierarchy")
    assert with_baseline(added) == (added, False)


def test_compare_adds_none_and_says_so(tmp_path, capsys):
    code = main(["compare", "gridworld", "--conditions", "hierarchy", *TINY,
                 "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    assert "compare gridworld: added `none`, the baseline every difference is measured " \
           "against" in out
    assert "2 conditions x 2 runs" in out
    rows = {(r["condition"], r["metric"]): r for r in csv.DictReader(
        (tmp_path / "gridworld" / "metrics.csv").open())}
    assert {c for c, _ in rows} == {"none", "hierarchy"}
    assert rows[("hierarchy", "jumpstart")]["value"] != ""
    assert rows[("hierarchy", "jumpstart")]["p_value"] != ""
    assert "not measured" not in (tmp_path / "gridworld" / "compare.md").read_text()


def test_compare_with_none_prints_no_notice(tmp_path, capsys):
    assert main(["compare", "gridworld", "--conditions", "none,hierarchy", *TINY,
                 "--dry-run", "--out", str(tmp_path)]) == 0
    assert "added" not in capsys.readouterr().out


def test_reproduce_without_none_measures_nothing_against_another_condition(tmp_path, capsys):
    assert main(["reproduce", "gridworld", "--conditions", "hierarchy",
                 *TINY[:-2], "--out", str(tmp_path)]) == 0
    report = (tmp_path / "gridworld" / "report.md").read_text()
    assert "(not measured: the levels are fractions of the curve of `none`, which did not " \
           "run)" in report
    assert "the claim needs both conditions `none` and `hierarchy`" in report
    assert "| 40 % |" not in report  # no threshold table built on hierarchy's own curve


def test_numpy_scalars_are_written_as_plain_numbers():
    """The pooled tables' p-values come from numpy (the nested bootstrap): the CSV holds the
    number, never numpy's repr ("np.float64(0.46)"), and an integer stays an integer."""
    from fconcepts.metrics import Metric

    rows = [Metric("toy", "cond", "final_performance_noninferior", np.float64(-1.65), None,
                   None, np.float64(0.4595), np.float64(0.919)),
            Metric("toy", "cond", "time_to_x_runs_censored", np.int64(12), None, None, None)]
    text = metrics_csv(rows)
    assert "np." not in text
    table = list(csv.DictReader(io.StringIO(text)))
    assert (table[0]["value"], table[0]["p_value"], table[0]["p_holm"]) == ("-1.65", "0.4595",
                                                                            "0.919")
    assert table[1]["value"] == "12"
