"""The tables of ``compare.md``: what each cell says, checked on hand-made rows."""

import math

from fconcepts.compare import cell, fmt_value, metric_table, noninferiority_table
from fconcepts.metrics import Metric


def row(condition, metric, value, lo=None, hi=None, p=None, p_holm=None, method="BCa"):
    return Metric("toy", condition, metric, value, lo, hi, p, p_holm, method)


def test_cells_print_effect_sizes_and_small_p_values_as_a_floor():
    r = row("c", "jumpstart", 889.6, 876.3, 901.9, 4.27e-184, 4.27e-183)
    assert cell(r) == "+889.6 [+876.3, +901.9] (p < 1e-10)"
    assert cell(row("c", "jumpstart", 1.0, 0.5, 1.5, 0.01, 0.0312)) == \
        "+1.0 [+0.5, +1.5] (p 0.031)"


def test_a_time_never_reached_is_said_so_never_zero():
    r = row("c", "time_to_90_runs", math.inf, 400.0, math.inf, method="percentile")
    assert cell(r) == "not reached [400, not reached]"
    assert fmt_value(math.inf, "time_to_90_runs_diff") == "+inf"
    assert fmt_value(math.nan, "time_to_90_runs_diff") == "undefined"


def test_a_percentile_fall_back_is_marked():
    r = row("c", "jumpstart", 3.0, 3.0, 3.0, 0.0, 0.0,
            "percentile (BCa undefined: every resample gives the same value)")
    assert cell(r).endswith("\u2020")
    assert not cell(row("c", "time_to_50_runs", 4.0, 3.0, 5.0, method="percentile")) \
        .endswith("\u2020")


def test_the_baseline_against_itself_is_a_dash_and_its_own_figures_are_shown():
    lines = metric_table([row("none", "jumpstart", 0.0, 0.0, 0.0),
                          row("none", "final_performance", 69.1, 68.6, 69.6)],
                         ["none"], ("jumpstart", "final_performance"))
    assert lines[-1] == "| `none` | \u2014 | 69.1 [68.6, 69.6] |"


def test_noninferiority_verdicts_use_holm_not_the_bound_alone():
    """A bound above -margin (-0.8 > -1) whose Holm-corrected p is 0.13 is not a verdict
    of non-inferiority; one whose Holm p is 0.0001 is."""
    rows = [row("a", "final_performance_noninferior", -0.8, p=0.04, p_holm=0.13,
                method="one-sided"),
            row("b", "final_performance_noninferior", 0.9, p=1e-5, p_holm=1e-4,
                method="one-sided"),
            row("c", "final_performance_noninferior", -4.1, p=1.0, p_holm=1.0,
                method="one-sided")]
    table = noninferiority_table(rows, ["none", "a", "b", "c"])
    assert table[2] == "| `a` | -0.8: not shown (p 0.13) |"
    assert table[3] == "| `b` | +0.9: **non-inferior** (p 0.0001) |"
    assert table[4] == "| `c` | -4.1: not shown (p 1) |"
