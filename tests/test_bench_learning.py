"""``fconcepts bench --only learning --quick --json`` runs and reports the transfer bench's fields
(issue 14): every condition's steps per second on both worlds, and each ratio to ``none`` with
its goal. Nothing about speed is asserted (timing is never tested; see benchmarks/RESULTS.md)."""

import json

from fconcepts.bench import bench_learning as bl
from fconcepts.cli import main


def test_the_conditions_are_the_baseline_the_paper_and_the_mapping_free_one():
    assert bl.TIMED_CONDITIONS == ("none", "hierarchy", bl.MAPPING_FREE)
    assert bl.SPEED_GOALS == {"hierarchy": 0.5, bl.MAPPING_FREE: 0.25}
    labels = [label for label, *_ in bl.bench_cases(quick=True)]
    assert labels == ["taxi", "grid20"]


def test_quick_learning_bench_reports_its_fields(capsys):
    assert main(["bench", "--only", "learning", "--quick", "--json"]) == 0
    records = {r["name"]: r for r in map(json.loads, capsys.readouterr().out.splitlines())}
    for name in ("learner.kernel_steps_per_s", "learner.python_steps_per_s",
                 "learner.kernel_over_python"):
        assert records[name]["value"] > 0
    for world in ("taxi", "grid20"):
        for cond in bl.TIMED_CONDITIONS:
            rec = records[f"target.{world}.steps_per_s.{cond}"]
            assert rec["unit"] == "steps/s" and rec["value"] > 0
            assert rec["params"]["steps"] > 0 and rec["params"]["world"] == world
        for cond, goal in bl.SPEED_GOALS.items():
            rec = records[f"target.{world}.{cond}_over_none_speed"]
            p = rec["params"]
            assert rec["unit"] == "ratio" and rec["value"] > 0 and p["goal"] == goal
            assert p["meets_goal"] == (rec["value"] >= goal)
            assert len(p["per_run_quartiles"]) == 3
    grid = records["target.grid20.steps_per_s.none"]["params"]
    assert grid["case"] == "gridworld" and grid["map"] == bl.GRID_MAP
    assert grid["source_states"] == 4 * 306  # the 20 x 20 map's 306 free cells, 4 headings
