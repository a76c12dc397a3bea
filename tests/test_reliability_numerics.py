"""Reliability, numerics (issue 5): property tests of the loaders on hostile input (they raise
``InputError`` and nothing else) and of clustering and the hierarchy on adversarial points (one
point, one action, all identical, 1e90 and 1e-300 magnitudes, u = 0, duplicates, extreme
weights): nothing crashes and the invariants hold. The learner stays finite and in its bounds on
worlds with large rewards, and says so clearly when it cannot.

Extends ``test_clustering.py::test_edge_inputs``, ``test_hierarchy.py::test_edge_hierarchies``
and ``test_learning.py::test_huge_rewards_raise_instead_of_nan`` from fixed cases to generated
ones.
"""

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fconcepts import concept_files
from fconcepts.clustering import BSAS
from fconcepts.errors import InputError
from fconcepts.functional import (
    MAX_MAGNITUDE,
    FunctionalPoints,
    distance,
    distances_to,
    points_from_arrays,
    points_from_qtable,
)
from fconcepts.hierarchy import Hierarchy
from fconcepts.learning import LearnerConfig, QLearner, learn
from fconcepts.worlds import FiniteWorld
from fconcepts.worlds import gridworld as gw

SETTINGS = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}

# ---- hostile values for the loaders -------------------------------------------------------------

NASTY_SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**400, 10**400),
    st.sampled_from([None, True, "", "nan", "1.5", "inf", "x", 1e308, -1e-320, 10**20]),
    st.text(max_size=3))
NASTY = st.recursive(NASTY_SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=2), inner, max_size=2)),
    max_leaves=12)


def matrices(elements, max_n=6, max_m=4):
    """Lists of lists, usually rectangular, sometimes ragged."""
    return st.integers(1, max_n).flatmap(lambda n: st.integers(1, max_m).flatmap(
        lambda m: st.lists(st.lists(elements, min_size=m, max_size=m), min_size=n, max_size=n)))


FLOATISH = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                     st.integers(-10**310, 10**310), st.sampled_from(["1", "nan", "x", None]))


def check_points(p: FunctionalPoints) -> None:
    assert p.q.dtype == p.u.dtype == np.float64 and p.q.shape == p.u.shape
    assert p.q.ndim == 2 and p.n_points >= 1 and p.n_actions >= 1
    assert np.all(np.isfinite(p.q)) and np.all(np.isfinite(p.u)) and np.all(p.u >= 0)
    assert np.all(np.abs(p.q) <= MAX_MAGNITUDE) and np.all(p.u <= MAX_MAGNITUDE)
    assert p.weights.shape == (p.n_points,) and np.all(p.weights > 0)


@settings(max_examples=300, **SETTINGS)
@given(st.one_of(NASTY, matrices(FLOATISH)), st.one_of(NASTY, matrices(FLOATISH)),
       st.one_of(st.none(), NASTY, st.lists(FLOATISH, min_size=1, max_size=6)))
def test_points_from_arrays_raises_only_input_error(q, u, w):
    try:
        p = points_from_arrays(q, u, w)
    except InputError:
        return
    check_points(p)
    np.testing.assert_array_equal(p.q, np.array(q, dtype=np.float64))  # taken as given


MAGNITUDE = st.sampled_from([0.0, 1e-300, 1e-200, 1e-160, 1e-9, 0.5, 1.0, 3e5, 1e90, 1e100,
                             1e101, 1e300])
SIGNED = st.tuples(MAGNITUDE, st.sampled_from([-1.0, 1.0])).map(lambda t: t[0] * t[1])


@st.composite
def qtables(draw):
    n, m = draw(st.integers(1, 8)), draw(st.integers(1, 4))
    Q = np.array(draw(st.lists(SIGNED, min_size=n * m, max_size=n * m))).reshape(n, m)
    U = np.array(draw(st.lists(MAGNITUDE, min_size=n * m, max_size=n * m))).reshape(n, m)
    C = np.array(draw(st.lists(st.sampled_from([0, 0, 1, 7]), min_size=n * m,
                               max_size=n * m)), dtype=float).reshape(n, m)
    if draw(st.booleans()):  # a NaN, inf or negative entry somewhere
        arr = (Q, U, C)[draw(st.integers(0, 2))]
        arr.flat[draw(st.integers(0, n * m - 1))] = draw(st.sampled_from([np.nan, np.inf,
                                                                          -np.inf, -1.0]))
    return Q, U, C


@settings(max_examples=300, **SETTINGS)
@given(qtables())
def test_points_from_qtable_invariants(table):
    Q, U, C = table
    try:
        p = points_from_qtable(Q, U, C)
    except InputError:
        bad = (~np.isfinite(Q)).any() or (~np.isfinite(U)).any() or (U < 0).any() or \
            (~np.isfinite(C)).any() or (C < 0).any() or (np.abs(Q) > MAX_MAGNITUDE).any() or \
            (U > MAX_MAGNITUDE).any()
        kept = (C > 0).any(axis=1) & (Q != 0).any(axis=1)
        with np.errstate(all="ignore"):  # U / L beyond range is the remaining refusal
            big = np.abs(U[kept]) / np.abs(Q[kept]).max(axis=1, keepdims=True) > \
                MAX_MAGNITUDE / np.sqrt(Q.shape[1])
        assert bad or not kept.any() or big.any()
        return
    check_points(p)
    # SPEC 3: a point iff some action was tried and Q_s is not all zero (however small)
    kept = np.flatnonzero((C > 0).any(axis=1) & (Q != 0).any(axis=1))
    np.testing.assert_array_equal(p.rows, kept)
    assert sorted([*p.rows.tolist(), *p.dropped.tolist()]) == list(range(len(Q)))
    np.testing.assert_allclose(np.linalg.norm(p.q, axis=1), 1.0, rtol=1e-12)  # eq. 6
    big = np.abs(Q[kept]).max(axis=1, keepdims=True)
    np.testing.assert_allclose(p.q, (Q[kept] / big) / np.linalg.norm(Q[kept] / big, axis=1,
                                                                        keepdims=True),
                               rtol=1e-12, atol=1e-300)


def test_tiny_rows_normalise_exactly():
    """1e-200 squared underflows: the norm is taken of the scaled row instead."""
    p = points_from_qtable([[1e-200, 1e-200, 0.0], [3e-170, 4e-170, 0.0]], np.zeros((2, 3)),
                           np.ones((2, 3)))
    np.testing.assert_allclose(p.q, [[2**-0.5, 2**-0.5, 0], [0.6, 0.8, 0]], rtol=1e-15)
    normal = points_from_qtable([[3.0, 4.0]], [[0.0, 0.0]], [[1, 1]])
    assert normal.q.tolist() == [[0.6, 0.8]]  # ordinary rows unchanged, bit for bit


@settings(max_examples=100, **SETTINGS)
@given(NASTY, NASTY, NASTY, NASTY)
def test_distance_raises_only_input_error(q1, u1, q2, u2):
    for fn in (distance, distances_to):
        try:
            d = fn(q1, u1, q2, u2)
        except InputError:
            continue
        assert np.all(np.asarray(d) >= 0)  # never NaN: inputs that would give it are refused


# ---- concept files: mutated documents -----------------------------------------------------------


@pytest.fixture(scope="module")
def base_doc():
    rng = np.random.default_rng(0)
    q, u = rng.normal(size=(12, 3)), rng.random((12, 3)) * 0.1
    h = Hierarchy.build((q, u), [0.3, 0.8, 1.5, 3.0])
    assert h.n_levels >= 3
    return concept_files.to_dict(h)


def _paths(doc, prefix=()):
    """Every (path, value) in a JSON document."""
    yield prefix, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


def _at(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def _check_loaded(h: Hierarchy) -> None:
    """What a loaded hierarchy promises whatever file it came from."""
    rows = np.sort(np.concatenate([c.states for c in h.levels[0].concepts]))
    assert np.all(np.diff(rows) > 0)
    for i, lev in enumerate(h.levels):
        assert lev.level == i + 1 and lev.n_concepts >= 1
        states = np.sort(np.concatenate([c.states for c in lev.concepts]))
        np.testing.assert_array_equal(states, rows)  # each level partitions the same rows
        if i:
            assert lev.n_concepts <= h.levels[i - 1].n_concepts  # levels never grow
            kids = np.sort(np.concatenate([c.children for c in lev.concepts]))
            np.testing.assert_array_equal(kids, np.arange(h.levels[i - 1].n_concepts))
        for arr in (lev.center_q, lev.center_u, lev.action_values):
            assert arr.shape == (lev.n_concepts, h.n_actions) and np.all(np.isfinite(arr))
        assert np.all(lev.center_u >= 0) and np.all(lev.weights > 0)
    assert 0 <= h.top_concept().id < h.levels[-1].n_concepts
    h.to_arrays()


MUTATIONS = st.sampled_from(["delete", "replace", "wrap", "duplicate"])


@settings(max_examples=400, **SETTINGS)
@given(st.data(), MUTATIONS, NASTY)
def test_mutated_concept_documents(tmp_path_factory, base_doc, data, how, value):
    doc = copy.deepcopy(base_doc)
    paths = [p for p, _ in _paths(doc) if p]
    path = data.draw(st.sampled_from(paths))
    parent, key = _at(doc, path[:-1]), path[-1]
    if how == "delete":
        del parent[key]
    elif how == "replace":
        parent[key] = value
    elif how == "wrap":
        parent[key] = [parent[key]]
    elif isinstance(parent, list):
        parent.insert(key, copy.deepcopy(parent[key]))
    else:
        parent[f"{key}_"] = parent[key]
    file = tmp_path_factory.mktemp("mut") / "h.json"
    try:
        file.write_text(json.dumps(doc, allow_nan=True))
    except (ValueError, RecursionError):
        return
    try:
        h = concept_files.load(file)
    except InputError as exc:
        assert str(file) in str(exc)
        return
    _check_loaded(h)


@settings(max_examples=300, **SETTINGS)
@given(st.data())
def test_truncated_or_corrupted_concept_text(tmp_path_factory, base_doc, data):
    text = concept_files._dumps(base_doc)
    last = text.rindex("}")
    file = tmp_path_factory.mktemp("cut") / "h.json"
    how = data.draw(st.sampled_from(["truncate", "byte", "token"]))
    if how == "truncate":
        cut = data.draw(st.integers(0, last - 1))
        file.write_text(text[:cut])
        with pytest.raises(InputError, match="h.json"):
            concept_files.load(file)
        return
    raw = bytearray(text.encode())
    i = data.draw(st.integers(0, len(raw) - 1))
    if how == "byte":
        raw[i] = data.draw(st.integers(0, 255))
    else:
        token = data.draw(st.sampled_from([b"NaN", b"Infinity", b"-1e400", b"1e400", b"null",
                                           b'"x"', b"[]", b"{}", b"9" * 30]))
        raw[i:i + data.draw(st.integers(0, 5))] = token
    file.write_bytes(bytes(raw))
    try:
        h = concept_files.load(file)
    except InputError:
        return
    _check_loaded(h)


def test_huge_numbers_in_concept_files(tmp_path, base_doc):
    for mutate in (lambda d: d["levels"][0]["concepts"][0].update(weight=10**400),
                   lambda d: d["levels"][0]["concepts"][0]["center_q"].__setitem__(0, 10**400),
                   lambda d: d["levels"][0]["concepts"][0]["states"].__setitem__(0, 10**30),
                   lambda d: d.update(thresholds=[10**400])):
        doc = copy.deepcopy(base_doc)
        mutate(doc)
        (tmp_path / "h.json").write_text(json.dumps(doc))
        with pytest.raises(InputError, match="h.json"):
            concept_files.load(tmp_path / "h.json")
    (tmp_path / "deep.json").write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(InputError, match="nested too deeply"):
        concept_files.load(tmp_path / "deep.json")


# ---- clustering and the hierarchy on adversarial points -----------------------------------------

ADV_Q = st.sampled_from([0.0, 1e-300, -1e-300, 1e-150, 1e-9, -0.3, 0.5, 1.0, -1.0, 1e45, -1e90,
                         1e90, 1e100, -1e100])
ADV_U = st.sampled_from([0.0, 0.0, 1e-300, 1e-9, 0.1, 1.0, 1e50, 1e100])
ADV_W = st.sampled_from([1e-100, 1e-9, 1.0, 3.0, 1e9, 1e100])
ADV_EPS = st.sampled_from([1e-300, 1e-12, 0.01, 0.3, 1.0, 10.0, 1e6, 1e300])


@st.composite
def adversarial(draw):
    """Points from hostile building blocks: few distinct rows repeated (duplicates), extreme
    magnitudes and uncertainties, optionally extreme weights."""
    m = draw(st.integers(1, 4))
    distinct = draw(st.integers(1, 6))
    base_q = np.array(draw(st.lists(ADV_Q, min_size=distinct * m, max_size=distinct * m)))
    base_u = np.array(draw(st.lists(ADV_U, min_size=distinct * m, max_size=distinct * m)))
    base_q, base_u = base_q.reshape(distinct, m), base_u.reshape(distinct, m)
    if draw(st.booleans()):
        base_u[:] = 0.0  # u = 0 everywhere
    pick = np.array(draw(st.lists(st.integers(0, distinct - 1), min_size=1, max_size=25)))
    q, u = base_q[pick], base_u[pick]
    w = np.array(draw(st.lists(ADV_W, min_size=len(pick), max_size=len(pick)))) \
        if draw(st.booleans()) else None
    eps = sorted(set(draw(st.lists(ADV_EPS, min_size=1, max_size=4))))
    return q, u, w, eps


# Eq. 11's products w q / (u + delta) underflow when w / (u + delta) is as small as the input
# limits allow (1e-100 / 1e100 = 1e-200) and |q| < 1e-108: the centre may then be off by that.
UNDERFLOW = 1e-100


def rounding(members):
    """How far eq. 11's running sums may put a centre outside its members' range: a few ulps per
    member, and underflow."""
    return (4 + len(members)) * np.spacing(np.abs(members).max(0)) + UNDERFLOW


def assert_within(centre, members):
    """Eq. 11 is a weighted mean: inside the members' range, up to its rounding."""
    slack = rounding(members)
    assert np.all(centre >= members.min(0) - slack) and np.all(centre <= members.max(0) + slack)


@settings(max_examples=250, **SETTINGS)
@given(adversarial(), st.sampled_from(["bsas", "mbsas"]), st.booleans())
def test_bsas_on_adversarial_points(pts, algorithm, centre_unc):
    q, u, w, eps = pts
    b = BSAS(eps=eps[0], algorithm=algorithm,
             concept_uncertainty="spread+centre" if centre_unc else "spread").fit(q, u, w)
    k = b.n_clusters_
    assert sorted(set(b.labels_.tolist())) == list(range(k))  # a partition, no empty cluster
    assert np.all(np.isfinite(b.centers_q_)) and np.all(np.isfinite(b.centers_u_))
    assert np.all(b.centers_u_ >= 0)
    for c in range(k):
        members = q[b.labels_ == c]
        assert_within(b.centers_q_[c], members)
        if len(members) == 1 and not centre_unc:  # one member: its q exactly, U_FC = 0
            assert np.array_equal(b.centers_q_[c], members[0])
            assert np.all(b.centers_u_[c] == 0)
    if np.all(q == q[0]) and eps[0] >= 2 * rounding(q).max():
        assert k == 1  # identical points are one concept (see the test below)


@settings(max_examples=200, **SETTINGS)
@given(adversarial(), st.sampled_from(["bsas", "mbsas"]), st.booleans(), st.booleans(),
       st.booleans())
def test_hierarchy_on_adversarial_points(tmp_path_factory, pts, algorithm, centre_unc, skip,
                                         inherit):
    q, u, w, eps = pts
    h = Hierarchy.build((q, u, w), eps, algorithm=algorithm, skip_unmerged=skip,
                        concept_uncertainty="spread+centre" if centre_unc else "spread",
                        action_values="inherit" if inherit else "centre")
    assert 1 <= h.n_levels <= len(eps)
    assert all(lev.n_concepts > 1 for lev in h.levels[:-1])  # stops only at one concept
    _check_loaded(h)
    total = len(q) if w is None else float(np.sum(w))
    for lev in h.levels:
        assert math.isclose(float(lev.weights.sum()), total, rel_tol=1e-9)
    # the concept file holds it exactly, extreme values included
    path = concept_files.save(h, tmp_path_factory.mktemp("adv") / "h.json")
    back = concept_files.load(path)
    for a, b in zip(h.levels, back.levels, strict=True):
        np.testing.assert_array_equal(a.center_q, b.center_q)
        np.testing.assert_array_equal(a.center_u, b.center_u)
        np.testing.assert_array_equal(a.action_values, b.action_values)


def test_one_point_one_action_and_identical_points():
    h = Hierarchy.build(([[1e-300]], [[0.0]]), [1e-300, 1.0])
    assert h.counts() == [1] and h.levels[0].center_q.tolist() == [[1e-300]]
    assert h.levels[0].center_u.tolist() == [[0.0]]
    q = np.full((40, 2), -1e90)
    h = Hierarchy.build((q, np.zeros_like(q)), [1e76, 1e80])  # above the centre's rounding
    assert h.counts() == [1] and h.top_concept().weight == 40
    np.testing.assert_allclose(h.levels[0].center_q, q[:1], rtol=1e-14)


def test_identical_points_are_one_concept_at_any_threshold():
    q = np.full((40, 2), -1e90)  # (w / delta) q rounds: the centre is off by ~1e74
    assert Hierarchy.build((q, np.zeros_like(q)), [1e-12]).counts() == [1]


# ---- the learner on worlds with large rewards ---------------------------------------------------


def random_world(seed, scale, S=6, m=3):
    rng = np.random.default_rng(seed)
    ns = rng.integers(0, S, (S, m))
    rw = rng.normal(size=(S, m)) * scale
    te = rng.random((S, m)) < 0.2
    return FiniteWorld.from_deterministic(ns, rw, te, rng.dirichlet(np.ones(S)), noise=0.1), rw


@settings(max_examples=40, **SETTINGS)
@given(st.integers(0, 10**6), st.integers(0, 100), st.sampled_from([0.0, 0.5, 0.9, 0.99]),
       st.sampled_from([0.1, 1.0]))
def test_learner_stays_finite_and_bounded(seed, exponent, gamma, alpha):
    """With Q = 0 at the start, every Q(s, a) stays within [min(0, r_min), max(0, r_max)] /
    (1 - gamma): each update is a convex mix of Q and a target inside that interval."""
    world, rw = random_world(seed, 10.0**exponent)
    cfg = LearnerConfig(alpha=alpha, gamma=gamma, max_steps=100)
    res = learn(world, 30, config=cfg, seed=seed)
    lo, hi = min(0.0, rw.min()) / (1 - gamma), max(0.0, rw.max()) / (1 - gamma)
    slack = 1e-9 * max(abs(lo), abs(hi))
    assert np.all(np.isfinite(res.Q)) and np.all(np.isfinite(res.U)) and np.all(res.U >= 0)
    assert np.all(res.Q >= lo - slack) and np.all(res.Q <= hi + slack)
    assert np.all(np.isfinite(res.returns))


def test_gridworld_with_million_rewards_stays_finite():
    grid = gw.load_map()
    big = gw.GridRewards(step=-1e6, bump=-1e7, goal=1e8)
    world = gw.gridworld_world(grid, rewards=big)
    res = QLearner(world, gw.target_perception(grid).percept).learn(200, seed=0)
    assert np.all(np.isfinite(res.Q)) and np.all(np.isfinite(res.U))
    assert res.Q.min() >= -1e7 / 0.1 and res.Q.max() <= 1e8 / 0.1
    p = points_from_qtable(res.Q, res.U, res.C)  # and its points cluster
    assert Hierarchy.build(p, [0.1, 0.5, 0.9]).n_levels >= 1


def test_overflowing_q_raises_clear_error():
    """A loop of -1e308 rewards: Q tends to -1e308 / (1 - gamma), beyond the float range."""
    world = FiniteWorld.from_outcomes([[[(1.0, 0, -1e308, False)]]], [1.0])
    with pytest.raises(FloatingPointError, match="NaN or infinite.*rescale the rewards"):
        learn(world, 1, config=LearnerConfig(alpha=0.5, gamma=0.9, max_steps=500), seed=0)


def test_overflowing_uncertainty_raises_clear_error():
    """Rewards of 1e200 keep Q finite, but the variance of the targets overflows to inf."""
    world = FiniteWorld.from_outcomes([[[(0.5, 0, 1e200, True), (0.5, 0, -1e200, True)]]], [1.0])
    with pytest.raises(FloatingPointError, match="NaN or infinite"):
        learn(world, 20, seed=0)


