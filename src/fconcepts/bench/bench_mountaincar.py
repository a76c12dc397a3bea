"""Mountain Car (issue 15): the continuous world's steps per second against the taxi's, and
(without ``--quick``) its full protocol's wall time against the taxi's, both in one command.

Steps: the target learner of ``none`` (the case's own learner parameters) on ``runs`` runs of
500 episodes of each world, interleaved (run k of the taxi, then run k of the car), each
``learn`` call timed by this thread's CPU time; the ratio's goal is :data:`STEP_GOAL`.
Protocol: ``fconcepts reproduce`` of each case (500 runs x 500 episodes, ``none`` and
``hierarchy``: source, clustering, runs on every core, report, figures and, for the car, its
checks with the Gymnasium sample) into a temporary folder, wall time; goal
:data:`PROTOCOL_GOAL` (the car's at most 3 times the taxi's).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

STEP_GOAL = 0.7  # the car's steps per second over the taxi's
PROTOCOL_GOAL = 3.0  # the car's full protocol over the taxi's, wall time
CASES = ("taxi", "mountaincar")


def _step_rates(runs: int, episodes: int = 500) -> list[dict]:
    from fconcepts.experiments import ProtocolConfig, make_case
    from fconcepts.learning import QLearner

    setups = {}
    for case in CASES:
        cfg = ProtocolConfig(case=case)
        world, perceptions = make_case(cfg)
        setups[case] = (world, perceptions["target"].percept, cfg.learner,
                        cfg.seeds.runs(runs))
        QLearner(world, setups[case][1], cfg.learner).learn(1, seed=0)  # compile apart
    steps = {c: np.zeros(runs, np.int64) for c in CASES}
    secs = {c: np.zeros(runs) for c in CASES}
    for k in range(runs):
        for case in CASES:
            world, percept, learner, run_seeds = setups[case]
            agent = QLearner(world, percept, learner)
            t0 = time.thread_time()
            agent.learn(episodes, seed=run_seeds[k])
            secs[case][k] = time.thread_time() - t0
            steps[case][k] = agent.steps_done
    rate = {c: steps[c].sum() / secs[c].sum() for c in CASES}
    out = [{"name": f"mountaincar.steps_per_s.{c}", "value": rate[c], "unit": "steps/s",
            "params": {"case": c, "condition": "none", "runs": runs, "episodes": episodes,
                       "steps": int(steps[c].sum())}} for c in CASES]
    ratio = rate["mountaincar"] / rate["taxi"]
    out.append({"name": "mountaincar.steps_over_taxi", "value": ratio, "unit": "ratio",
                "params": {"goal": STEP_GOAL, "meets_goal": bool(ratio >= STEP_GOAL)}})
    return out


def _protocols() -> list[dict]:
    from fconcepts.cli_protocol import check_jobs
    from fconcepts.experiments import ProtocolConfig
    from fconcepts.reproduce import run_case

    jobs = check_jobs(None)  # every core, as the command's default
    wall = {}
    with tempfile.TemporaryDirectory() as tmp:
        for case in CASES:
            t0 = time.perf_counter()
            run_case(ProtocolConfig(case=case), Path(tmp), jobs=jobs)
            wall[case] = time.perf_counter() - t0
    out = [{"name": f"mountaincar.protocol_s.{c}", "value": wall[c], "unit": "s",
            "params": {"case": c, "runs": 500, "episodes": 500, "jobs": jobs,
                       "conditions": "none,hierarchy"}} for c in CASES]
    ratio = wall["mountaincar"] / wall["taxi"]
    out.append({"name": "mountaincar.protocol_over_taxi", "value": ratio, "unit": "ratio",
                "params": {"goal": PROTOCOL_GOAL, "meets_goal": bool(ratio <= PROTOCOL_GOAL)}})
    return out


def run(quick: bool = False) -> list[dict]:
    """Measure and return benchmark records ``{name, value, unit, params}``."""
    return _step_rates(4 if quick else 40) + ([] if quick else _protocols())
