"""``fconcepts bench --only mountaincar --quick --json`` reports the car's steps per second
beside the taxi's, measured in the same command, and their ratio with its goal (issue 15).
Nothing about speed is asserted (timing is never tested; see benchmarks/RESULTS.md)."""

import json

from fconcepts.bench import bench_mountaincar as bm
from fconcepts.cli import main


def test_quick_bench_reports_the_ratio_to_the_taxi(capsys):
    assert main(["bench", "--only", "mountaincar", "--quick", "--json"]) == 0
    records = {r["name"]: r for r in map(json.loads, capsys.readouterr().out.splitlines())}
    for case in bm.CASES:
        rec = records[f"mountaincar.steps_per_s.{case}"]
        assert rec["unit"] == "steps/s" and rec["value"] > 0 and rec["params"]["steps"] > 0
    ratio = records["mountaincar.steps_over_taxi"]
    want = (records["mountaincar.steps_per_s.mountaincar"]["value"]
            / records["mountaincar.steps_per_s.taxi"]["value"])
    assert abs(ratio["value"] - want) < 1e-12 and ratio["params"]["goal"] == bm.STEP_GOAL
    assert ratio["params"]["meets_goal"] == (ratio["value"] >= bm.STEP_GOAL)
    assert "mountaincar.protocol_over_taxi" not in records  # the protocols: without --quick
