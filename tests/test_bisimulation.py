"""The known-model reference (issue 14): the exact transport solver, the bisimulation metric
between the source's empirical model and the target's true model, its matching, and the
``bisimulation`` condition end to end (n/a on Mountain Car)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from fconcepts import bisimulation as bis
from fconcepts._kernels.transport import bases, transport, workspace
from fconcepts.cli import main
from fconcepts.conditions import CONDITIONS, not_applicable
from fconcepts.errors import InputError
from fconcepts.experiments import ProtocolConfig, case_context, make_case, run_one, train_source
from fconcepts.identification import SourceModel
from fconcepts.worlds import FiniteWorld

# -- the transport solver -------------------------------------------------------------------


def solve(a, b, C, store=None, p=0):
    ws = workspace(8)
    C = np.asarray(C, float)
    ws.cost[:C.shape[0], :C.shape[1]] = C
    return transport(np.asarray(a, float), 0, len(a), np.asarray(b, float), 0, len(b), ws,
                     bases(0, 8) if store is None else store, p)


def linprog_cost(a, b, C):
    """The same problem as a linear program (the naive reference), solved to feasibility
    tolerances of 1e-10: HiGHS's default 1e-7 takes a reduced cost of 6e-8 for optimal and
    misses the least cost by 2e-8 (hypothesis found such a case)."""
    n, m = C.shape
    eq = np.zeros((n + m, n * m))
    for i in range(n):
        eq[i, i * m:(i + 1) * m] = 1.0
    for j in range(m):
        eq[n + j, j::m] = 1.0
    return linprog(C.ravel(), A_eq=eq, b_eq=np.concatenate([a, b]), bounds=(0, None),
                   method="highs", options={"primal_feasibility_tolerance": 1e-10,
                                            "dual_feasibility_tolerance": 1e-10}).fun


def test_transport_hand_worked():
    # 2 x 2: x11 = s, x12 = 0.7 - s, x21 = 0.4 - s, x22 = s - 0.1 with 0.1 <= s <= 0.4;
    # cost s + 3 (0.7 - s) + 2 (0.4 - s) + (s - 0.1) = 2.8 - 3 s, least at s = 0.4: 1.6
    assert solve([0.7, 0.3], [0.4, 0.6], [[1, 3], [2, 1]])[0] == pytest.approx(1.6, abs=1e-12)
    # the crossed plan is free, the identity plan would cost 1
    assert solve([0.5, 0.5], [0.5, 0.5], [[1, 0], [0, 1]])[0] == pytest.approx(0.0, abs=1e-12)
    # 1 x N and N x 1: the only plan, sum_j b_j C_1j
    assert solve([1.0], [0.2, 0.3, 0.5], [[4, 1, 2]]) == pytest.approx((2.1, 0))
    assert solve([0.2, 0.3, 0.5], [1.0], [[4], [1], [2]]) == pytest.approx((2.1, 0))
    # on a line, cost |i - j|: the earth mover's distance is the area between the two CDFs,
    # |0.5 - 0.2| + |0.8 - 0.5| = 0.6
    C = np.abs(np.subtract.outer(np.arange(3), np.arange(3)))
    assert solve([0.5, 0.3, 0.2], [0.2, 0.3, 0.5], C)[0] == pytest.approx(0.6, abs=1e-12)


problems = st.integers(1, 6).flatmap(lambda n: st.integers(1, 6).flatmap(lambda m: st.tuples(
    st.lists(st.floats(0.01, 1.0), min_size=n, max_size=n),
    st.lists(st.floats(0.01, 1.0), min_size=m, max_size=m),
    st.one_of(st.lists(st.floats(0.0, 10.0), min_size=n * m, max_size=n * m),
              st.lists(st.integers(0, 2).map(float), min_size=n * m, max_size=n * m)),
    st.lists(st.floats(0.0, 10.0), min_size=n * m, max_size=n * m))))


@settings(max_examples=150, deadline=None)
@given(problems)
def test_transport_equals_linprog(problem):
    """Random small problems (integer costs: ties and degenerate plans), solved cold, then
    warm from the kept basis with other costs, both equal to scipy's linear program."""
    a, b, C, C2 = problem
    a, b = np.array(a) / sum(a), np.array(b) / sum(b)
    C, C2 = np.reshape(C, (a.size, b.size)), np.reshape(C2, (a.size, b.size))
    store = bases(1, 8)
    val, piv = solve(a, b, C, store)
    assert piv >= 0 and val == pytest.approx(linprog_cost(a, b, C), abs=1e-9)
    val2, piv2 = solve(a, b, C2, store)  # from the kept basis
    assert piv2 >= 0 and val2 == pytest.approx(linprog_cost(a, b, C2), abs=1e-9)


# -- the metric on a hand-worked pair --------------------------------------------------------

def hand_pair(extra_action: bool = False):
    """Source (its empirical model): x0 --0--> x1 or x2 (1/2 each); x1 ends with reward 1, x2
    with 0. Target (its true model): t0 --0--> t1 or t2 (1/2 each); t1 ends with 0, t2 with
    1 (the rewarding successor the other way round). With ``extra_action``, an action 1 that
    does what action 0 does, but ends t0's episode with reward 5; the source tried it in x1
    and x2, never in x0."""
    m = 2 if extra_action else 1
    x, a, x2, r = [0, 0, 1, 2], [0, 0, 0, 0], [1, 2, -1, -1], [0.0, 0.0, 1.0, 0.0]
    if extra_action:
        x, a, x2, r = x + [1, 2], a + [1, 1], x2 + [-1, -1], r + [1.0, 0.0]
    model = SourceModel.from_log(x, a, x2, r, np.ones(len(x)), 3, m)
    rows = [[(0.5, 1, 0.0, False), (0.5, 2, 0.0, False)], [(1.0, 1, 0.0, True)],
            [(1.0, 2, 1.0, True)]]
    extra = [[(1.0, 0, 5.0, True)], rows[1], rows[2]]
    world = FiniteWorld.from_outcomes([[o, extra[s]][:m] for s, o in enumerate(rows)],
                                      [1.0, 0.0, 0.0])
    return model, world


# c_T = c_R = 1/2. Pairs reaching only ends: d(x1, t1) = |1 - 0| / 2 = 0.5, d(x1, t2) = 0,
# d(x2, t1) = 0, d(x2, t2) = 0.5; with the terminals: d(x1, end) = 0.5, d(x2, end) = 0,
# d(end, t1) = 0, d(end, t2) = 0.5. Then W(x0, t0) over [[0.5, 0], [0, 0.5]]: the crossed plan,
# 0, so d(x0, t0) = 0 (the identity plan would give 0.25); d(x0, t1) = 0 + W(x0, end) / 2 =
# (0.5 * 0.5 + 0.5 * 0) / 2 = 0.125; d(x0, t2) = 0.5 + 0.125 = 0.625; d(x1, t0) = 0.5 +
# W(end, t0) / 2 = 0.5 + (0.5 * 0 + 0.5 * 0.5) / 2 = 0.625; d(x2, t0) = 0.125;
# d(end, t0) = 0.125 and d(x0, end) = 0.125.
HAND_D = [[0.0, 0.125, 0.625], [0.625, 0.5, 0.0], [0.125, 0.0, 0.5]]


def test_metric_hand_worked():
    model, world = hand_pair()
    out = bis.bisimulation_metric(model, world, np.arange(3), c_t=0.5)
    np.testing.assert_allclose(out.d, HAND_D, atol=1e-12)
    np.testing.assert_allclose(out.to_end, [0.125, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(out.from_end, [0.125, 0.0, 0.5], atol=1e-12)
    assert out.converged and out.change == 0.0 and out.capped == 0
    np.testing.assert_array_equal(out.nearest_source(), [0, 2, 1])
    # c_R only scales d (the fixed point is linear in it): the matching stays
    twice = bis.bisimulation_metric(model, world, np.arange(3), c_t=0.5, c_r=1.0)
    np.testing.assert_allclose(twice.d, 2 * np.array(HAND_D), atol=1e-12)
    np.testing.assert_array_equal(twice.nearest_source(), [0, 2, 1])


def test_untried_actions_are_left_out_of_the_max():
    """Action 1 differs from action 0 only in t0 (reward 5, the end). x0 never tried it: its
    row stays (had it counted, even as the end, d(x0, t0) would be |0 - 5| / 2 = 2.5 at
    least); x1 and x2 tried it: d(x1, t0) = max(0.625, |1 - 5| / 2) = 2 and d(x2, t0) =
    max(0.125, 5 / 2) = 2.5, the rest as before (t1, t2 and the ends are unchanged)."""
    model, world = hand_pair(extra_action=True)
    out = bis.bisimulation_metric(model, world, np.arange(3), c_t=0.5)
    np.testing.assert_allclose(out.d, [[0.0, 0.125, 0.625], [2.0, 0.5, 0.0], [2.5, 0.0, 0.5]],
                               atol=1e-12)
    np.testing.assert_array_equal(out.nearest_source(), [0, 2, 1])
    model_none = SourceModel.from_log([0, 0, 1], [0, 0, 0], [1, 2, -1], [0.0, 0.0, 1.0],
                                      np.ones(3), 3, 2)  # x2 tried nothing
    out = bis.bisimulation_metric(model_none, world, np.arange(3), c_t=0.5)
    assert out.eligible.tolist() == [True, True, False]
    np.testing.assert_array_equal(out.d[2], 0.0)  # an empty max
    assert 2 not in out.nearest_source()  # and never matched


def test_an_aliasing_target_weighs_its_world_states_alike():
    """Target ids {0: world states 0 and 1, 1: state 2}: id 0's reward is the mean of its two
    states', its next-id distribution their average."""
    world = FiniteWorld.from_outcomes(
        [[[(1.0, 2, 2.0, False)]], [[(0.5, 0, 4.0, False), (0.5, 2, 4.0, False)]],
         [[(1.0, 2, 0.0, True)]]], [1.0, 0.0, 0.0])
    side = bis.target_side(world, np.array([0, 0, 1]))
    np.testing.assert_allclose(side.reward, [3.0, 0.0])
    assert side.off.tolist() == [0, 2, 3]
    assert side.next.tolist() == [1, 0, -1]  # first seen first (world order)
    np.testing.assert_allclose(side.p, [0.75, 0.25, 1.0])


# -- invariants ------------------------------------------------------------------------------

def random_world(seed: int, S: int, m: int, noise: float) -> FiniteWorld:
    rng = np.random.default_rng(seed)
    te = rng.random((S, m)) < 0.2
    return FiniteWorld.from_deterministic(rng.integers(0, S, (S, m)), rng.normal(size=(S, m)),
                                          te, np.full(S, 1 / S), noise=noise if m > 1 else 0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10 ** 6), st.integers(2, 6), st.integers(1, 3), st.sampled_from([0, 0.2]),
       st.floats(0.3, 0.95))
def test_a_relabelled_copy_is_at_distance_zero_and_matched(seed, S, m, noise, c_t):
    """The target is the source's own world with its ids permuted: d >= 0 everywhere,
    d(x, perm(x)) = 0, and the matching recovers the permutation wherever no other source
    state is as near (exactly bisimilar states may tie)."""
    world = random_world(seed, S, m, noise)
    model = SourceModel.from_outcome_counts(world, np.arange(S), world.prob * 1000.0)
    perm = np.random.default_rng(seed + 1).permutation(S)
    out = bis.bisimulation_metric(model, world, perm, c_t=c_t, tol=1e-12)
    assert out.converged and np.all(out.d >= 0) and np.all(out.to_end >= 0)
    diag = out.d[np.arange(S), perm]
    np.testing.assert_allclose(diag, 0.0, atol=1e-9)
    match = out.nearest_source()
    for x in range(S):
        others = np.delete(out.d[:, perm[x]], x)
        if others.min() > 1e-6:
            assert match[perm[x]] == x
        else:
            assert out.d[match[perm[x]], perm[x]] <= 1e-9
    # a renumbering of the target's ids renumbers the columns of d, bit for bit
    again = bis.bisimulation_metric(model, world, np.arange(S), c_t=c_t, tol=1e-12)
    np.testing.assert_array_equal(out.d[:, perm], again.d)


def test_errors_say_what_is_wrong():
    model, world = hand_pair()
    with pytest.raises(InputError, match="c_t must lie in"):
        bis.bisimulation_metric(model, world, np.arange(3), c_t=1.0)
    with pytest.raises(InputError, match="one target id per world state"):
        bis.bisimulation_metric(model, world, np.arange(2), c_t=0.5)
    with pytest.raises(InputError, match="dense from 0"):
        bis.bisimulation_metric(model, world, np.array([0, 2, 2]), c_t=0.5)
    with pytest.raises(InputError, match="matrix"):
        bis.nearest_source(np.zeros(3))
    with pytest.raises(InputError, match="NaN"):
        bis.nearest_source(np.full((2, 2), np.nan))
    with pytest.raises(InputError, match="no source state is eligible"):
        bis.nearest_source(np.zeros((2, 2)), np.zeros(2, bool))
    with pytest.raises(InputError, match="one bool per source state"):
        bis.nearest_source(np.zeros((2, 2)), np.ones(3, bool))
    np.testing.assert_array_equal(bis.nearest_source([[1.0, 0.0], [1.0, 2.0]]), [0, 0])  # ties


# -- the condition ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def grid():
    cfg = ProtocolConfig(case="gridworld", runs=2, episodes=3, source_episodes=300,
                         greedy_episodes=1)
    world, perceptions = make_case(cfg)
    return cfg, case_context(cfg, world, perceptions, train_source(cfg, world, perceptions))


def test_the_condition_advises_with_the_matched_source_state(grid):
    cfg, ctx = grid
    setup = CONDITIONS["bisimulation"].setup(ctx, cfg.seeds.run(0))
    metric = bis.bisimulation_metric(ctx.source_model, ctx.world, ctx.target_percept,
                                     c_t=cfg.learner.gamma)
    truth = setup.transfer.identification.truth
    np.testing.assert_array_equal(truth, metric.nearest_source()[ctx.target_percept])
    # the rest is oracle-state's: the same base, only the source state per world state differs
    oracle = CONDITIONS["oracle-state"].setup(ctx, cfg.seeds.run(0)).transfer
    assert oracle.identification.model is setup.transfer.identification.model
    assert (oracle.advise_visits, oracle.handover) == (setup.transfer.advise_visits,
                                                       setup.transfer.handover)


def test_with_the_exact_source_model_it_is_oracle_state(grid):
    """Given the source's exact model the matching is the true source state wherever no other
    source state is bisimilar, and the runs are oracle-state's bit for bit."""
    cfg, ctx = grid
    from dataclasses import replace

    exact = SourceModel.from_outcome_counts(ctx.world, ctx.source_percept,
                                            ctx.world.prob * 1000.0)
    ctx2 = replace(ctx, source_model=exact)
    truth = CONDITIONS["bisimulation"].setup(ctx2, cfg.seeds.run(0)).transfer.identification.truth
    assert np.mean(truth == ctx.source_percept) > 0.98
    for seed in cfg.seeds.runs(2):
        out = run_one(cfg, ctx2, seed, conditions=("oracle-state", "bisimulation"))
        for f in ("returns", "lengths", "advised", "advised_optimal"):
            np.testing.assert_array_equal(out[f"oracle-state/{f}"], out[f"bisimulation/{f}"])


def test_compare_runs_it_and_the_car_reports_it_na(tmp_path, capsys):
    out = tmp_path / "g"
    assert main(["compare", "gridworld", "--runs", "2", "--episodes", "5", "--source-episodes",
                 "300", "--conditions", "none,oracle-state,bisimulation", "--no-figures",
                 "--resamples", "50", "--out", str(out)]) == 0
    md = (out / "gridworld" / "compare.md").read_text()
    assert "| `bisimulation` |" in md and "(needs the target's true model" in md
    with np.load(out / "gridworld" / "results.npz") as z:
        assert z["bisimulation_returns"].shape == (2, 5)
    car = tmp_path / "c"
    assert main(["compare", "mountaincar", "--runs", "2", "--episodes", "2", "--source-episodes",
                 "50", "--conditions", "none,bisimulation", "--no-figures", "--resamples",
                 "50", "--out", str(car)]) == 0
    assert "mountaincar: `bisimulation` n/a: mountaincar is stepped" in capsys.readouterr().out
    md = (car / "mountaincar" / "compare.md").read_text()
    assert "n/a on this case (not run): `bisimulation`: mountaincar is stepped" in md
    with np.load(car / "mountaincar" / "results.npz") as z:
        assert "none_returns" in z and not any(k.startswith("bisimulation") for k in z)
    world, _ = make_case(ProtocolConfig(case="mountaincar"))
    assert set(not_applicable(["none", "oracle-state", "bisimulation"], world)) == {
        "bisimulation"}
    with pytest.raises(InputError, match="sampled model"):
        bis.bisimulation_metric(SourceModel.from_outcome_counts(
            world, np.zeros(world.n_states, np.int64), np.ones(world.n_outcomes)), world,
            np.zeros(world.n_states, np.int64), c_t=0.9)
