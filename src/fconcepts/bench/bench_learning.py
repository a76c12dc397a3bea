"""Learner throughput: kernel steps per second against the pure-Python reference loop.

World: Dietterich's taxi (500 states, 6 actions, action noise 0.1) when the worlds module has
it, else a random world of that size. Compile (or cache-load) time is reported apart.
"""

from __future__ import annotations

import time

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


# conditions timed on the taxi protocol: the baseline, the paper's lookup, and the
# identification filter (which runs on every step of an episode)
TIMED_CONDITIONS = ("none", "hierarchy", "localisation", "localisation-short")


def _transfer_rates(quick: bool) -> list[dict]:
    """Target steps per second on the paper's taxi protocol, per condition, and the ratio to
    ``none`` measured in the same call."""
    from fconcepts.conditions import CONDITIONS
    from fconcepts.experiments import (
        ProtocolConfig,
        case_context,
        make_case,
        seeds,
        train_source,
    )

    cfg = ProtocolConfig(case="taxi")
    world, perceptions = make_case(cfg)
    source = train_source(cfg, world, perceptions)
    ctx = case_context(cfg, world, perceptions, source)
    target = perceptions["target"].percept
    runs, episodes = (5, 500) if quick else (40, 500)
    run_seeds = seeds(cfg.with_(runs=runs))[1]
    rates = {}
    for name in TIMED_CONDITIONS:
        setup = CONDITIONS[name].setup(ctx, run_seeds[0])
        QLearner(world, target, cfg.learner, q_init=setup.q_init).learn(
            1, seed=0, transfer=setup.transfer)  # compile apart
        steps, seconds = 0, 0.0
        for k in range(runs):
            setup = CONDITIONS[name].setup(ctx, run_seeds[k])
            agent = QLearner(world, target, cfg.learner, q_init=setup.q_init)
            t0 = time.perf_counter()
            agent.learn(episodes, seed=run_seeds[k], transfer=setup.transfer)
            seconds += time.perf_counter() - t0
            steps += agent.steps_done
        rates[name] = (steps / seconds, steps)
    params = {"world": "taxi", "runs": runs, "episodes": episodes,
              "levels": source.hierarchy.n_levels, "source_states": source.model.n_states}
    out = []
    for name, (rate, steps) in rates.items():
        out.append({"name": f"target.steps_per_s.{name}", "value": rate, "unit": "steps/s",
                    "params": {**params, "steps": steps}})
    for name in TIMED_CONDITIONS[1:]:
        out.append({"name": f"target.{name}_over_none_speed",
                    "value": rates[name][0] / rates["none"][0], "unit": "ratio",
                    "params": params})
    return out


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
