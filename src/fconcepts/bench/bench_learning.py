"""Learner throughput: kernel steps per second against the pure-Python reference loop, and the
target's steps per second with and without transfer.

Learner: Dietterich's taxi (500 states, 6 actions, action noise 0.1) when the worlds module
has it, else a random world of that size. Compile (or cache-load) time is reported apart.

Transfer (issue 14): ``none``, the paper's ``hierarchy`` and the best mapping-free condition
(:data:`MAPPING_FREE`) on the paper's taxi protocol and on the grid world with the 20 x 20 map
(:data:`GRID_MAP`), each condition's steps per second over ``none``'s measured in the same
command beside its goal (:data:`SPEED_GOALS`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fconcepts import reference
from fconcepts.learning import LearnerConfig, QLearner, rng_state
from fconcepts.worlds import FiniteWorld


def bench_world() -> tuple[FiniteWorld, str]:
    """The taxi world if available, else a random 500 x 6 world with noise 0.1."""
    try:
        from fconcepts.worlds.taxi import taxi_world
    except ImportError:
        rng = np.random.default_rng(0)
        S, m = 500, 6
        ns = rng.integers(0, S, (S, m))
        rw = -np.ones((S, m))
        te = rng.random((S, m)) < 0.01
        rw[te] = 20.0
        return FiniteWorld.from_deterministic(ns, rw, te, np.full(S, 1 / S), 0.1), "random-500x6"
    return taxi_world(), "taxi"


def _kernel_rate(world, n_episodes: int, repeats: int) -> tuple[float, int]:
    best = 0.0
    steps = 0
    for r in range(repeats):
        agent = QLearner(world, config=LearnerConfig(max_steps=1000))
        t0 = time.perf_counter()
        agent.learn(n_episodes, seed=r)
        dt = time.perf_counter() - t0
        steps = agent.steps_done
        best = max(best, steps / dt)
    return best, steps


def _python_rate(world, n_episodes: int) -> tuple[float, int]:
    cfg = LearnerConfig(max_steps=1000)
    shape = (world.n_states, world.n_actions)
    Q, U, C = np.zeros(shape), np.full(shape, cfg.U0), np.zeros(shape, np.int64)
    t0 = time.perf_counter()
    _, lengths, _, _ = reference.run_episodes(world, np.arange(world.n_states), Q, U, C,
                                              np.zeros(shape), np.zeros(shape), rng_state(0),
                                              cfg, n_episodes)
    dt = time.perf_counter() - t0
    return lengths.sum() / dt, int(lengths.sum())


# The conditions of the transfer bench (issue 14): the baseline, the paper's lookup, and the
# project's best mapping-free condition, through its alias `mapping-free`
# (fconcepts.conditions.MAPPING_FREE says which condition it stands for).
MAPPING_FREE = "mapping-free"
TIMED_CONDITIONS = ("none", "hierarchy", MAPPING_FREE)
# the goal of each condition's steps per second over none's, measured in the same command
SPEED_GOALS = {"hierarchy": 0.5, MAPPING_FREE: 0.25}
ROLES = {"none": "baseline", "hierarchy": "paper", MAPPING_FREE: "mapping-free"}
# the shipped 20 x 20 grid map of the bench's second world (no aliasing for the target's 5x5
# sensor; tests/test_maps.py)
GRID_MAP = "scattered20.txt"


def bench_cases(quick: bool) -> list[tuple[str, str, dict, int, int]]:
    """``(label, case, options, runs, episodes)`` of each world the transfer bench times: the
    paper's taxi protocol, and the grid world on the 20 x 20 map. ``quick`` takes fewer runs
    of the same protocol (500 episodes), so that its ratios estimate the same figures."""
    from importlib import resources

    grid = str(resources.files("fconcepts.worlds").joinpath("maps", GRID_MAP))
    return [("taxi", "taxi", {}, 5 if quick else 40, 500),
            ("grid20", "gridworld", {"map": grid}, 1 if quick else 20, 500)]


def _transfer_case(label: str, case: str, options: dict, runs: int,
                   episodes: int) -> list[dict]:
    """Target steps per second of :data:`TIMED_CONDITIONS` on one case's protocol, and each
    condition's ratio to ``none`` (with its goal).

    The runs are interleaved (run k of every condition, then run k + 1), so that a change of
    the machine's load falls on all conditions alike; each ``learn`` call is timed by the CPU
    time of this thread, which runs the kernel (on a shared machine, wall time also counts
    the time other processes hold the core). Compilation (or the cache load) is done apart.
    """
    from fconcepts.conditions import CONDITIONS
    from fconcepts.experiments import (
        ProtocolConfig,
        case_context,
        make_case,
        seeds,
        train_source,
    )

    cfg = ProtocolConfig(case=case, options=options)
    world, perceptions = make_case(cfg)
    source = train_source(cfg, world, perceptions)
    ctx = case_context(cfg, world, perceptions, source)
    target = perceptions["target"].percept
    run_seeds = seeds(cfg.with_(runs=runs))[1]
    for name in TIMED_CONDITIONS:  # compile (or load the cache) apart
        setup = CONDITIONS[name].setup(ctx, run_seeds[0])
        QLearner(world, target, cfg.learner, q_init=setup.q_init).learn(
            1, seed=0, transfer=setup.transfer)
    steps = {name: np.zeros(runs, np.int64) for name in TIMED_CONDITIONS}
    seconds = {name: np.zeros(runs) for name in TIMED_CONDITIONS}
    for k in range(runs):
        for name in TIMED_CONDITIONS:
            setup = CONDITIONS[name].setup(ctx, run_seeds[k])
            agent = QLearner(world, target, cfg.learner, q_init=setup.q_init)
            t0 = time.thread_time()
            agent.learn(episodes, seed=run_seeds[k], transfer=setup.transfer)
            seconds[name][k] = time.thread_time() - t0
            steps[name][k] = agent.steps_done
    params = {"world": label, "case": case, **{k: Path(v).name for k, v in options.items()},
              "runs": runs, "episodes": episodes, "levels": source.hierarchy.n_levels,
              "source_states": source.model.n_states, "target_ids": int(target.max()) + 1}
    rate = {name: steps[name].sum() / seconds[name].sum() for name in TIMED_CONDITIONS}
    out = [{"name": f"target.{label}.steps_per_s.{name}", "value": rate[name],
            "unit": "steps/s", "params": {**params, "role": ROLES[name],
                                          "steps": int(steps[name].sum())}}
           for name in TIMED_CONDITIONS]
    base = steps["none"] / seconds["none"]
    for name in TIMED_CONDITIONS[1:]:
        per_run = steps[name] / seconds[name] / base  # the same run k of both conditions
        ratio = rate[name] / rate["none"]
        out.append({"name": f"target.{label}.{name}_over_none_speed", "value": ratio,
                    "unit": "ratio",
                    "params": {**params, "role": ROLES[name], "goal": SPEED_GOALS[name],
                               "meets_goal": bool(ratio >= SPEED_GOALS[name]),
                               "per_run_quartiles": [round(float(x), 3) for x in
                                                     np.quantile(per_run, [0.25, 0.5, 0.75])]}})
    return out


def _transfer_rates(quick: bool) -> list[dict]:
    """The transfer bench on every world of :func:`bench_cases`."""
    return [rec for case in bench_cases(quick) for rec in _transfer_case(*case)]


def run(quick: bool = False) -> list[dict]:
    """Measure and return benchmark records ``{name, value, unit, params}``."""
    world, label = bench_world()
    t0 = time.perf_counter()
    QLearner(world).learn(1, seed=0)  # first call: compile, or load the numba cache
    first_call = time.perf_counter() - t0
    n_ep = 2000 if quick else 20000
    k_rate, k_steps = _kernel_rate(world, n_ep, 2 if quick else 5)
    p_rate, p_steps = _python_rate(world, 5 if quick else 20)
    params = {"world": label, "n_states": world.n_states, "n_actions": world.n_actions}
    return [
        {"name": "learner.first_call", "value": first_call, "unit": "s",
         "params": {**params, "note": "numba compile or cache load"}},
        {"name": "learner.kernel_steps_per_s", "value": k_rate, "unit": "steps/s",
         "params": {**params, "episodes": n_ep, "steps": k_steps}},
        {"name": "learner.python_steps_per_s", "value": p_rate, "unit": "steps/s",
         "params": {**params, "steps": p_steps}},
        {"name": "learner.kernel_over_python", "value": k_rate / p_rate, "unit": "ratio",
         "params": params},
        *(_transfer_rates(quick) if label == "taxi" else []),
    ]
