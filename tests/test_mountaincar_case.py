"""The Mountain Car case end to end (issue 15): registered like the others (but not in
``all``), ``reproduce`` with its checks, ``compare`` with the known-mapping conditions,
``worlds show --png``."""

import json

import numpy as np
import pytest

from fconcepts import cases
from fconcepts.cli import main


def test_registered_by_name_not_in_all():
    assert "mountaincar" in cases.names() and "mountaincar" not in cases.builtin_names()
    case = cases.get("mountaincar")
    assert case.learner.gamma == 0.99 and case.source_episodes == 10000
    assert case.thresholds[0] < case.thresholds[-1] == 1.0


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc")
    assert main(["reproduce", "mountaincar", "--runs", "3", "--episodes", "15",
                 "--source-episodes", "300", "--greedy-episodes", "4", "--jobs", "2",
                 "--out", str(out)]) == 0
    return out / "mountaincar"


def test_reproduce_runs_the_protocol_and_the_checks(reproduced):
    cfg = json.loads((reproduced / "config.json").read_text())["protocol"]
    assert cfg["case"] == "mountaincar" and cfg["sensor"] == "grid"
    assert cfg["learner"]["gamma"] == 0.99 and cfg["conditions"] == ["none", "hierarchy"]
    with np.load(reproduced / "results.npz") as z:
        r = z["none_returns"]
        assert r.shape == (3, 15) and np.all(r == -z["none_lengths"])  # -1 a step
        assert np.all(z["hierarchy_advised"].sum(axis=1) > 0)
    report = (reproduced / "report.md").read_text()
    checks = (reproduced / "checks.md").read_text()
    assert checks in report.replace("\n\n## Mountain Car", "\n## Mountain Car")
    for s in ("grid 20x20", "grid 17x23 shifted by 0.5 cell", "height 8 x speed 5"):
        assert s in checks
    assert "| `none` |" in checks and "| `hierarchy` |" in checks  # the Gymnasium sample
    assert "3 runs of each condition" in checks and "4 episodes each" in checks
    assert (reproduced / "concepts_plane.png").read_bytes()[:4] == b"\x89PNG"


def test_compare_runs_the_known_mapping_conditions(tmp_path):
    conds = "none,oracle-q,oracle-state,pi-reuse,localisation"
    assert main(["compare", "mountaincar", "--runs", "2", "--episodes", "4",
                 "--source-episodes", "300", "--conditions", conds, "--no-figures",
                 "--out", str(tmp_path)]) == 0
    with np.load(tmp_path / "mountaincar" / "results.npz") as z:
        for c in conds.split(","):
            assert z[f"{c}_returns"].shape == (2, 4)
    text = (tmp_path / "mountaincar" / "compare.md").read_text()
    assert "| `oracle-q` |" in text and "| `localisation` |" in text


def test_worlds_show_png(tmp_path, capsys):
    png = tmp_path / "mc.png"
    assert main(["worlds", "show", "mountaincar", "--option", "sensor=physical",
                 "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "target sensor: height 8 x speed 5 x direction (80 ids)" in out
    assert "actions: 3 (push left, no push, push right)" in out
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_sensitivity_runs_on_the_car(tmp_path):
    out = tmp_path / "sens"
    assert main(["sensitivity", "mountaincar", "--runs", "2", "--episodes", "5",
                 "--source-episodes", "300", "--groups", "thresholds", "--jobs", "1",
                 "--no-figures", "--out", str(out)]) == 0
    md = (out / "mountaincar" / "sensitivity.md").read_text()
    assert "| base | the case's defaults |" in md and md.count("| thresholds |") == 2
    # x 0.5 and x 2 of the case's twelve thresholds: twelve levels each
    rows = [ln for ln in md.splitlines() if ln.startswith("| thresholds |")]
    assert len(rows[0].split("|")[3].split(",")) == 12
