"""The Mountain Car case's own checks (issue 15, parts 2 and 5), run after the protocol's runs
(``Case.checks``; ``checks.md`` and a section of ``report.md``):

- the sensors: for every pair, how the ids relate (for each id of one, how many ids of the
  other share its continuous states, weighted by visits) and how far from Markov each
  discretised process is (:mod:`fconcepts.worlds.mountaincar_sensors`); the sampled model's
  error against the exact dynamics;
- Gymnasium: the target's final greedy policy of a sample of runs of every condition, rerun
  from their seeds (checked equal to the stored runs) and run in Gymnasium's own
  ``MountainCar-v0`` (its 200-step limit) through :class:`~fconcepts.worlds.mountaincar_env.
  SensorObservation`; value iteration on each sensor's empirical model, run the same way, as a
  reference (not a ceiling: the discretised process is not Markov).

The cells are weighted by the visits of the source's final policy (softmax at the learner's
last temperature), ``VISIT_EPISODES`` episodes from the source's check seed.
"""

from __future__ import annotations

import multiprocessing as mp

import numpy as np
import scipy.sparse as sp

from fconcepts import seeding
from fconcepts._kernels.mountaincar import cell_visits
from fconcepts.errors import require
from fconcepts.learning import QLearner, rng_state, sensor_bundle, world_bundle
from fconcepts.worlds.mountaincar import MountainCarWorld, model_error, model_matrix, sensors
from fconcepts.worlds.mountaincar_env import greedy_in_gymnasium, sensor_env
from fconcepts.worlds.mountaincar_sensors import AxisSensor, markov_spread, relation

VISIT_EPISODES = 2000
GYM_RUNS = 50  # the sample of runs checked in Gymnasium
GYM_EPISODES = 100


def visits(world: MountainCarWorld, percept: np.ndarray, Q: np.ndarray, tau: float,
           episodes: int = VISIT_EPISODES, max_steps: int = 1000, seed: int = 0) -> np.ndarray:
    """Visits of each cell by softmax over ``Q`` (of ``percept``'s ids) at ``tau``."""
    out = np.zeros(world.n_states, np.int64)
    cell_visits(world_bundle(world), sensor_bundle(percept), np.ascontiguousarray(Q), tau,
                episodes, max_steps, rng_state(seed), out)
    return out


def as_agent(sensor: AxisSensor, world: MountainCarWorld, percept: np.ndarray) -> AxisSensor:
    """``sensor`` renamed to an agent's ids (``percept``, over the world's cells, e.g. the
    protocol's permuted target ids)."""
    raw = sensor.over_cells(world.pos_edges, world.vel_edges)
    table = np.full(sensor.n_ids, -1, np.int64)
    table[raw] = percept
    require(bool(np.array_equal(table[raw], percept)) and table.min() >= 0,
            f"the agent's ids are not a renaming of sensor {sensor.name!r}'s")
    return sensor.relabelled(table)


def sensor_model(world: MountainCarWorld, ids: np.ndarray, w: np.ndarray) -> np.ndarray:
    """A sensor's empirical model: ``P[a, i, j]`` the probability that id ``i`` and action
    ``a`` lead to id ``j`` (column ``n_ids``: the episode ends), the cells of an id mixed by
    their weights ``w`` (uniformly in an id without weight)."""
    n, m, k = world.n_states, world.n_actions, int(ids.max()) + 1
    tot = np.bincount(ids, weights=w, minlength=k)
    wc = np.where(tot[ids] > 0, w / np.maximum(tot[ids], 1e-300),
                  1.0 / np.bincount(ids, minlength=k)[ids])
    W = sp.csr_matrix((wc, (ids, np.arange(n))), shape=(k, n))
    to_id = sp.csr_matrix((np.ones(n + 1), (np.arange(n + 1), np.append(ids, k))),
                          shape=(n + 1, k + 1))
    P = model_matrix(world)
    return np.stack([(W @ P[a::m] @ to_id).toarray() for a in range(m)])


def value_iteration(P: np.ndarray, gamma: float, tol: float = 1e-10) -> np.ndarray:
    """``Q`` of shape (n_ids, m) of reward -1 a step on the model ``P`` (see
    :func:`sensor_model`)."""
    m, k = P.shape[0], P.shape[1]
    q = np.zeros((k, m))
    for _ in range(100_000):
        v = np.append(q.max(axis=1), 0.0)  # the end is worth 0
        new = np.stack([-1.0 + gamma * P[a] @ v for a in range(m)], axis=1)
        if np.max(np.abs(new - q)) < tol:
            return new
        q = new
    return q


def sensor_lines(world: MountainCarWorld, all_sensors: dict[str, AxisSensor],
                 w: np.ndarray) -> list[str]:
    """The relation of every sensor pair and each sensor's distance from Markov."""
    cells = {k: s.over_cells(world.pos_edges, world.vel_edges) for k, s in all_sensors.items()}
    P = model_matrix(world)
    lines = ["| sensor | ids | ids visited | distance from Markov (mean TV) |", "|---|---|---|---|"]
    for k, s in all_sensors.items():
        seen = np.unique(cells[k][w > 0]).size
        lines.append(f"| {k}: {s.name} | {s.n_ids} | {seen} | "
                     f"{markov_spread(cells[k], P, w):.3f} |")
    lines += ["", "How the ids relate: each visited id of one sensor overlaps (shares visited "
                  "cells with) this many ids of the other, visit-weighted mean, and the "
                  "conditional entropy of the other's id given this one's (0: one id inside "
                  "one id).", "",
              "| each id of | overlaps ids of | how many (mean) | H(other id given id), bits |",
              "|---|---|---|---|"]
    names = list(all_sensors)
    for a in names:
        for b in names:
            if a != b:
                r = relation(cells[a], cells[b], w, a, b)
                lines.append(f"| {b} | {a} | {r.mean_sources:.2f} | "
                             f"{r.conditional_entropy:.2f} |")
    return lines


def _rerun(cfg, ctx, result, cond: str, k: int) -> np.ndarray:
    """Run ``k`` of ``cond`` again from its seed (as :func:`fconcepts.experiments.run_one`)
    and return the target's final Q, checked against the stored run."""
    from fconcepts.conditions import CONDITIONS

    seed = cfg.seeds.run(k)
    setup = CONDITIONS[cond].setup(ctx, seed)
    agent = QLearner(ctx.world, ctx.target_percept, cfg.learner, q_init=setup.q_init)
    res = agent.learn(cfg.episodes, seed=seed, transfer=setup.transfer, reuse=setup.reuse,
                      count_bonus=setup.count_bonus)
    require(bool(np.array_equal(res.returns, result.data[cond]["returns"][k])),
            f"the rerun of run {k} of {cond} differs from the stored one")
    return agent.Q


_SHARED: dict = {}  # what the forked workers of gym_sample read (set before forking)


def _gym_task(task: tuple[str, int]) -> tuple[float, float]:
    cond, k = task
    sh = _SHARED
    q = _rerun(sh["cfg"], sh["ctx"], sh["result"], cond, k)
    seed = int(seeding.named(sh["cfg"].seeds.run(k), "gymnasium").generate_state(1)[0])
    return greedy_in_gymnasium(sensor_env(sh["target"]), q, sh["episodes"], seed)


def gym_sample(result, ctx, target: AxisSensor, n_runs: int = GYM_RUNS,
               episodes: int = GYM_EPISODES, jobs: int = 1) -> dict[str, np.ndarray]:
    """Per condition, (success rate, mean steps) in Gymnasium of the sampled runs' final
    greedy policies, shape (n_sampled, 2); ``jobs`` processes (forked)."""
    cfg = result.config
    ks = np.unique(np.linspace(0, cfg.runs - 1, min(n_runs, cfg.runs)).astype(int))
    tasks = [(cond, int(k)) for cond in cfg.conditions for k in ks]
    _SHARED.update(cfg=cfg, ctx=ctx, result=result, target=target, episodes=episodes)
    try:
        if jobs > 1 and len(tasks) > 1 and "fork" in mp.get_all_start_methods():
            with mp.get_context("fork").Pool(min(jobs, len(tasks))) as pool:
                rows = pool.map(_gym_task, tasks, chunksize=1)
        else:
            rows = [_gym_task(t) for t in tasks]
    finally:
        _SHARED.clear()
    return {cond: np.array(rows[i * ks.size:(i + 1) * ks.size])
            for i, cond in enumerate(cfg.conditions)}


def _interval(d: np.ndarray, seed: int) -> tuple[float, float]:
    """A 95 % percentile bootstrap interval of the mean of ``d``."""
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, d.size, (2000, d.size))].mean(axis=1)
    return float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def gym_lines(sample: dict[str, np.ndarray], seed: int) -> list[str]:
    """The Gymnasium check's table (paired differences to ``none`` where it ran)."""
    lines = ["| condition | success rate | mean steps to the goal | success minus `none`'s "
             "[95% CI] |", "|---|---|---|---|"]
    base = sample.get("none")
    for cond, rows in sample.items():
        diff = "-"
        if base is not None and cond != "none":
            d = rows[:, 0] - base[:, 0]
            lo, hi = _interval(d, seed)
            diff = f"{d.mean():+.3f} [{lo:+.3f}, {hi:+.3f}]"
        steps = rows[:, 1][np.isfinite(rows[:, 1])]
        lines.append(f"| `{cond}` | {rows[:, 0].mean():.3f} | "
                     f"{steps.mean() if steps.size else float('nan'):.1f} | {diff} |")
    return lines


def _plane_figure(result, source: AxisSensor) -> list[str]:
    """``concepts_plane.png`` (and PDF): the concepts over the plane, a few levels."""
    from fconcepts.io import atomic_save_figure
    from fconcepts.worlds.mountaincar_render import concepts_plane

    fig = concepts_plane(result.source.hierarchy, source)
    for ext in ("png", "pdf"):
        atomic_save_figure(fig, result.folder / f"concepts_plane.{ext}")
    return ["The source's concepts over the (position, velocity) plane, each of its cells "
            "coloured by its concept (white: no functional point):", "",
            "![concepts_plane](concepts_plane.png)", ""]


def checks(result, world, perceptions, jobs: int = 1) -> list[str]:
    """The case's checks as markdown lines (the ``Case.checks`` hook), the Gymnasium check
    on ``jobs`` processes."""
    from fconcepts.experiments import case_context

    cfg = result.config
    opts = cfg.spec.build_kwargs(cfg.options)
    all_s = sensors(opts["source_bins"])
    src = perceptions["source"].percept
    tau = float(cfg.learner.temperature(cfg.source_episodes))
    w = visits(world, src, result.source.Q, tau, max_steps=cfg.learner.max_steps,
               seed=cfg.seeds.source_check())
    err = model_error(world)
    lines = ["## Mountain Car: sensors, model and Gymnasium", "",
             f"Cells: {world.shape[0]} x {world.shape[1]} (every sensor's edges and a "
             f"{opts['model_cells']} x {opts['model_cells']} grid). Sampled model: "
             f"{world.model_samples} x {world.model_samples} points per cell; against the "
             f"exact dynamics (20000 uniform states and actions) it has the exact outcome in "
             f"{err['covered']:.3f} of them, gives it mean probability {err['mass']:.3f}, and "
             f"its outcome distributions lie at mean total variation {err['tv']:.3f} from 64 "
             "fresh points of the cell.", "",
             f"Cells weighted by {int(w.sum())} visits of the source's final policy (softmax "
             f"at tau {tau:g}, {VISIT_EPISODES} episodes); the target is `{opts['sensor']}`.",
             "", *sensor_lines(world, all_s, w), ""]
    ctx = case_context(cfg, world, perceptions, result.source)
    target = as_agent(all_s[opts["sensor"]], world, perceptions["target"].percept)
    sample = gym_sample(result, ctx, target, episodes=cfg.greedy_episodes, jobs=jobs)
    n = next(iter(sample.values())).shape[0]
    lines += _plane_figure(result, all_s["source"])
    lines += [f"Final greedy policies in Gymnasium's `MountainCar-v0` (200-step limit), "
              f"{n} runs of each condition (evenly spaced run indices, rerun from their seeds "
              f"and checked equal to the stored runs), {cfg.greedy_episodes} episodes each:",
              "",
              *gym_lines(sample, cfg.seeds.bootstrap()), ""]
    lines += ["Value iteration (gamma "
              f"{cfg.learner.gamma:g}) on each sensor's empirical model (its cells mixed by "
              "the visits above), its greedy policy run the same way (a reference, not a "
              "ceiling: no discretised process is Markov):", "",
              "| sensor | success rate | mean steps to the goal |", "|---|---|---|"]
    seed = int(seeding.named(cfg.seeds.run(0), "gymnasium-vi").generate_state(1)[0])
    for k, s in all_s.items():
        ids = s.over_cells(world.pos_edges, world.vel_edges)
        q = value_iteration(sensor_model(world, ids, w), cfg.learner.gamma)
        rate, steps = greedy_in_gymnasium(sensor_env(s), q, cfg.greedy_episodes, seed)
        lines.append(f"| {k}: {s.name} | {rate:.3f} | {steps:.1f} |")
    q_cells = world.value_iteration(cfg.learner.gamma)
    cell_sensor = AxisSensor("the model's cells", world.pos_edges, world.vel_edges,
                             np.arange(world.n_states).reshape(world.shape))
    rate, steps = greedy_in_gymnasium(sensor_env(cell_sensor), q_cells, cfg.greedy_episodes,
                                      seed)
    lines.append(f"| the model's own cells ({world.n_states}) | {rate:.3f} | {steps:.1f} |")
    return lines
