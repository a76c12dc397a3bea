"""Each condition's distinctive behaviour, and the compare / sensitivity commands end to end."""

import csv
from typing import NamedTuple

import numpy as np

from fconcepts.cli import main
from fconcepts.conditions import CONDITIONS, shuffled_arrays
from fconcepts.conditions_identification import IDENTIFICATION
from fconcepts.experiments import (
    ProtocolConfig,
)
from fconcepts.hierarchy import HierarchyArrays
from fconcepts.learning import LearnerConfig, QLearner
from fconcepts.sensitivity import N_ORDERS, N_SOURCES, variants
from fconcepts.transfer import PolicyReuse, TransferPolicy
from fconcepts.worlds import FiniteWorld


def test_none_and_top_init_differ_only_in_initial_q(grid):
    _, ctx, run_seeds = grid
    none = CONDITIONS["none"].setup(ctx, run_seeds[0])
    top = CONDITIONS["top-init"].setup(ctx, run_seeds[0])
    assert none.q_init is None and none.transfer is None and none.reuse is None
    assert top.transfer is None and top.reuse is None
    np.testing.assert_array_equal(top.q_init, ctx.hierarchy.top_concept().action_values)


def test_shuffled_keeps_counts_and_values_but_moves_them(grid):
    _, ctx, run_seeds = grid
    arrays = ctx.hierarchy.to_arrays()
    a = CONDITIONS["shuffled"].setup(ctx, run_seeds[0]).transfer.arrays
    b = CONDITIONS["shuffled"].setup(ctx, run_seeds[0]).transfer.arrays
    c = CONDITIONS["shuffled"].setup(ctx, run_seeds[1]).transfer.arrays
    np.testing.assert_array_equal(a.level_offsets, arrays.level_offsets)
    np.testing.assert_array_equal(a.center_q, arrays.center_q)  # only the advice moves
    off = arrays.level_offsets
    for lo, hi in zip(off[:-1], off[1:], strict=True):  # same values within each level
        np.testing.assert_array_equal(np.sort(a.action_values[lo:hi], axis=0),
                                      np.sort(arrays.action_values[lo:hi], axis=0))
    assert not np.array_equal(a.action_values, arrays.action_values)
    np.testing.assert_array_equal(a.action_values, b.action_values)  # seeded per run
    assert not np.array_equal(a.action_values, c.action_values)


def test_shuffled_arrays_permutes_within_levels():
    class A(NamedTuple):
        action_values: np.ndarray
        level_offsets: np.ndarray
    av = np.arange(10.0).reshape(5, 2)
    out = shuffled_arrays(A(av, np.array([0, 3, 5])), np.random.default_rng(0))
    assert sorted(map(tuple, out.action_values[:3])) == sorted(map(tuple, av[:3]))
    assert sorted(map(tuple, out.action_values[3:])) == sorted(map(tuple, av[3:]))


def test_oracle_q_carries_the_source_q_through_the_true_mapping(grid):
    _, ctx, run_seeds = grid
    q0 = CONDITIONS["oracle-q"].setup(ctx, run_seeds[0]).q_init
    np.testing.assert_array_equal(q0[ctx.target_percept], ctx.source_Q[ctx.source_percept])


def test_mapping_free_conditions_never_get_world_state_inputs(grid):
    _, ctx, run_seeds = grid
    for cond in CONDITIONS.values():
        setup = cond.setup(ctx, run_seeds[0])
        if not cond.uses_mapping:
            assert setup.reuse is None
            assert setup.transfer is None or setup.transfer.query_points is None, cond.name
            ident = None if setup.transfer is None else setup.transfer.identification
            assert ident is None or ident.truth is None, cond.name
    assert {c.name for c in CONDITIONS.values() if c.uses_mapping} == {
        "oracle-q", "pi-reuse", "oracle-query", "oracle-state", "oracle-state-short",
        "bisimulation"}  # bisimulation: the target's true model, not the mapping
    # what reaches the kernels is checked apart: tests/test_relabelled.py


def chain(S=6):
    ns = np.array([[max(s - 1, 0), min(s + 1, S - 1)] for s in range(S)])
    rw = np.full((S, 2), -1.0)
    te = np.zeros((S, 2), bool)
    rw[S - 1, 1], te[S - 1, 1] = 10.0, True
    return FiniteWorld.from_deterministic(ns, rw, te, np.full(S, 1 / S))


def test_pi_reuse_follows_the_past_policy_with_probability_psi():
    world = chain()
    always = PolicyReuse(np.ones(world.n_states, np.int64), psi=1.0, upsilon=1.0)
    res = QLearner(world).learn(30, seed=0, reuse=always)
    assert res.C[:, 0].sum() == 0  # never went left
    np.testing.assert_array_equal(res.returns, 10.0 - (res.lengths - 1))
    never = PolicyReuse(np.ones(world.n_states, np.int64), psi=0.0, upsilon=1.0)
    assert QLearner(world).learn(30, seed=0, reuse=never).C[:, 0].sum() > 0


def test_oracle_query_looks_up_with_the_given_points():
    """Two level-1 concepts advising action 0 and action 1; every world state's query point is
    concept 1's centre, so every advised step takes action 1 (transfer tau 1e-3), whatever the
    target's own point says."""
    av = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    arrays = HierarchyArrays(av, np.zeros((3, 2)), av, np.array([0, 2, 3]), 2)
    world = FiniteWorld.from_outcomes([[[(1.0, 0, 0.0, False)]] * 2], [1.0])
    q = np.tile([0.0, 1.0], (1, 1))
    policy = TransferPolicy(arrays, tau=1e-3, query_points=(q, np.zeros((1, 2))))
    agent = QLearner(world, config=LearnerConfig(max_steps=2), q_init=np.array([1.0, 0.0]))
    res = agent.learn(1, seed=0, transfer=policy)
    # M = 0 -> level 2 (its only concept: action 0); then M = 1 -> level 1 -> concept 1
    np.testing.assert_array_equal(res.C, [[1, 1]])
    np.testing.assert_array_equal(res.level_advised, [0, 1, 1])


def test_sensitivity_variants_change_one_thing_each():
    base = ProtocolConfig(case="taxi", runs=10)
    vs = variants(base)
    groups = [v.group for v in vs]
    assert groups.count("order") == N_ORDERS and groups.count("source_seed") == N_SOURCES
    assert all(v.config.conditions == ("none", "hierarchy") for v in vs)
    assert all(v.config.seed == base.seed for v in vs)  # the target runs stay paired
    by = {(v.group, v.label): v.config for v in vs}
    assert by[("thresholds", "x 2")].thresholds == tuple(2 * t for t in base.thresholds)
    assert by[("transfer_tau", "tau = 0.1")].transfer_tau == 0.1
    assert by[("U0", "U0 = 10")].learner.U0 == 10.0
    assert len({v.config.order_seed for v in vs if v.group == "order"}) == N_ORDERS


def test_compare_end_to_end(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "gridworld", "--runs", "4", "--episodes", "20",
                 "--source-episodes", "300", "--no-figures", "--resamples", "100",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "oracle-q      jumpstart" in printed
    with open(out / "gridworld" / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["case", "condition", "metric", "value", "ci_low", "ci_high",
                             "p_value", "p_holm", "ci_method"]
    assert {r["condition"] for r in rows} == set(CONDITIONS)
    metrics = {r["metric"] for r in rows}
    assert metrics >= {"jumpstart", "jumpstart_improvement", "final_performance",
                       "final_performance_diff", "final_performance_noninferior",
                       "total_reward", "total_reward_gain", "transfer_ratio",
                       "advice_quality", "final_greedy", "final_greedy_success",
                       "final_greedy_success_noninferior", "total_time_90",
                       *(f"time_to_{x}{s}" for x in range(40, 100, 10)
                         for s in ("", "_runs", "_runs_censored", "_runs_diff"))}
    assert "asymptotic" not in metrics
    success = [float(r["value"]) for r in rows if r["metric"] == "final_greedy_success"]
    assert len(success) == len(CONDITIONS) and all(0.0 <= v <= 1.0 for v in success)
    quality = {r["condition"] for r in rows if r["metric"] == "advice_quality"}
    assert quality == {"hierarchy", "flat", "shuffled", "oracle-query", "oracle-state",
                       "oracle-state-short", "mapping-free", "bisimulation",
                       *(c.name for c in IDENTIFICATION)}
    for r in rows:
        if r["ci_low"] and "time" not in r["metric"]:  # BCa and percentile intervals of means
            assert float(r["ci_low"]) <= float(r["value"]) + 1e-9 <= float(r["ci_high"]) + 2e-9
        if r["metric"] == "jumpstart" and r["condition"] != "none":
            assert float(r["p_value"]) <= float(r["p_holm"]) <= 1.0
    md = (out / "gridworld" / "compare.md").read_text()
    assert "| `oracle-query` |" in md and "needs the true state mapping" in md
    assert "## Advice quality per level" in md


def test_sensitivity_end_to_end(tmp_path):
    out = tmp_path / "sens"
    assert main(["sensitivity", "taxi", "--runs", "3", "--episodes", "15",
                 "--source-episodes", "300", "--groups", "transfer_tau", "--out",
                 str(out)]) == 0
    md = (out / "taxi" / "sensitivity.md").read_text()
    assert md.count("| transfer_tau |") == 3 and "| base |" in md


def test_condition_parameters_reach_their_conditions(grid, tmp_path):
    """Every parameter of a condition is a protocol field: changing it changes the runs of its
    condition (and only where it should), and its flag reaches config.json."""
    from dataclasses import replace

    from fconcepts.conditions_base import ConditionParams
    from fconcepts.experiments import run_one

    cfg, ctx, run_seeds = grid

    def runs(**params):
        c = cfg.with_(conditions=("localisation-short", "pi-reuse", "reward-signature"),
                      condition_params=ConditionParams(**params))
        return run_one(c, replace(ctx, params=c.condition_params), run_seeds[0])

    base = runs()
    short = runs(short_advice=2)
    assert short["localisation-short/advised"].sum() < base["localisation-short/advised"].sum()
    np.testing.assert_array_equal(short["pi-reuse/returns"], base["pi-reuse/returns"])
    assert not np.array_equal(runs(reuse_upsilon=0.5)["pi-reuse/lengths"],
                              base["pi-reuse/lengths"])
    assert not np.array_equal(runs(localisation_c0=1.0)["localisation-short/returns"],
                              base["localisation-short/returns"])
    assert main(["reproduce", "gridworld", "--runs", "1", "--episodes", "5",
                 "--source-episodes", "50", "--conditions", "none", "--short-advice", "3",
                 "--localisation-c0", "10", "--no-figures", "--jobs", "1",
                 "--out", str(tmp_path)]) == 0
    import json
    saved = json.loads((tmp_path / "gridworld" / "config.json").read_text())["protocol"]
    assert saved["condition_params"]["short_advice"] == 3
    assert saved["condition_params"]["localisation_c0"] == 10.0
