"""oracle-state: localisation's own advice with the true source state (the evidence issue)."""

import numpy as np
import pytest

from fconcepts.conditions import CONDITIONS
from fconcepts.conditions_base import ConditionParams
from fconcepts.experiments import ProtocolConfig, case_context, make_case, run_one, train_source


@pytest.fixture(scope="module")
def grid():
    # the grid world is deterministic: a greedy advice is followed exactly
    cfg = ProtocolConfig(case="gridworld", runs=8, episodes=1, source_episodes=3000,
                         transfer_tau=1e-9, greedy_episodes=1,
                         condition_params=ConditionParams(reuse_psi=1.0, reuse_upsilon=1.0))
    world, perceptions = make_case(cfg)
    source = train_source(cfg, world, perceptions)
    return cfg, case_context(cfg, world, perceptions, source)


def test_oracle_state_follows_the_sources_greedy_policy_at_the_true_state(grid):
    """At transfer temperature ~0 the advice of the true state's source Q is the source's
    greedy action, so a target that meets only fresh states in its first episode walks the
    source's greedy policy: the same episode as pi-reuse with psi = 1 (which reads that policy
    through the true mapping every step), from the same start draw."""
    cfg, ctx = grid
    assert CONDITIONS["oracle-state"].uses_mapping
    for seed in cfg.seeds.runs(cfg.runs):
        out = run_one(cfg, ctx, seed, conditions=("oracle-state", "pi-reuse", "localisation"))
        for f in ("returns", "lengths"):
            np.testing.assert_array_equal(out[f"oracle-state/{f}"], out[f"pi-reuse/{f}"])
        assert out["oracle-state/advised"][0] == out["oracle-state/lengths"][0]


def test_oracle_state_keeps_its_conditions_schedule(grid):
    cfg, ctx = grid
    cfg = cfg.with_(episodes=30, transfer_tau=None)
    seed = cfg.seeds.run(0)
    out = run_one(cfg, ctx, seed, conditions=("oracle-state", "oracle-state-short",
                                              "localisation", "localisation-short"))
    H = ctx.hierarchy.n_levels
    short = cfg.condition_params.short_advice
    # advised levels: H - M for M < H (long), only M < short_advice (short), as localisation's
    for name, visits in (("oracle-state", H), ("oracle-state-short", short)):
        lv = out[f"{name}/level_advised"]
        used = np.flatnonzero(lv[1:]) + 1
        assert used.min() == max(1, H - visits + 1) and used.max() == H, (name, used)
    for a, b in (("oracle-state", "localisation"), ("oracle-state-short", "localisation-short")):
        la, lb = out[f"{a}/level_advised"], out[f"{b}/level_advised"]
        assert np.array_equal(la > 0, lb > 0)
