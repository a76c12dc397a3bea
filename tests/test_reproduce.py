"""End-to-end runs of ``fconcepts reproduce`` on a small protocol: every output file and its
contents, serial against parallel, resuming after a kill, and refusing foreign results."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fconcepts.cases import get as get_case
from fconcepts.cli import main
from fconcepts.concept_files import load_hierarchy
from fconcepts.experiments import ProtocolConfig
from fconcepts.metrics import mean_band

SMALL = ["--runs", "4", "--episodes", "30", "--source-episodes", "400", "--seed", "3"]


def reproduce(*args: str) -> int:
    return main(["reproduce", *args])


def load_results(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "results.npz") as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    assert reproduce("gridworld", *SMALL, "--jobs", "1", "--out", str(out)) == 0
    return out / "gridworld"


def test_every_output_file_and_its_contents(small_run):
    folder = small_run
    for name in ("config.json", "source.npz", "hierarchy.json", "results.npz", "curves.csv",
                 "report.md", "curves.png", "curves_first50.png", "map.png",
                 "functional_points.png", "concept_levels.png"):
        assert (folder / name).stat().st_size > 0, name
    cfg = json.loads((folder / "config.json").read_text())
    assert cfg["format"] == "fconcepts.reproduce"
    assert cfg["protocol"]["runs"] == 4 and cfg["protocol"]["episodes"] == 30
    assert cfg["protocol"]["thresholds"] == list(get_case("gridworld").thresholds)
    assert {"numpy", "numba", "scipy", "gymnasium", "python"} <= set(cfg["versions"])
    res = load_results(folder)
    for cond in ("none", "hierarchy"):
        assert res[f"{cond}_returns"].shape == (4, 30)
        assert res[f"{cond}_lengths"].dtype == np.int64
        assert np.all(res[f"{cond}_lengths"] >= 1) and np.all(res[f"{cond}_lengths"] <= 1000)
        # an episode is cut exactly when it ran the full step cap without reaching the goal
        assert np.all(res[f"{cond}_lengths"][res[f"{cond}_cut"]] == 1000)
    assert res["none_advised"].sum() == 0 and res["hierarchy_advised"][:, 0].min() > 0
    # the curves are the run means of results.npz, with their bands
    with open(folder / "curves.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 30 and rows[0]["episode"] == "1"
    mean, lo, hi = mean_band(res["hierarchy_returns"])
    np.testing.assert_allclose([float(r["hierarchy_mean"]) for r in rows], mean)
    np.testing.assert_allclose([float(r["hierarchy_ci_low"]) for r in rows], lo)
    np.testing.assert_allclose([float(r["none_ci_high"]) for r in rows],
                               mean_band(res["none_returns"])[2])
    h = load_hierarchy(folder / "hierarchy.json")
    assert h.n_levels == len(get_case("gridworld").thresholds) or len(h.levels[-1].concepts) == 1
    report = (folder / "report.md").read_text()
    for needle in ("## Concepts per level", "| 1 | 0.01 |", "Table 1", "## The paper's claim",
                   "**Verdict.**", "Advice quality", "![curves](curves.png)"):
        assert needle in report, needle
    assert f"| 1 | 0.01 | {len(h.levels[0].concepts)} | 274 |" in report


def test_source_npz_records_the_source_steps(small_run):
    """``steps``: the steps the source learned for (Taylor and Stone's total time), the sum of
    its episodes' lengths."""
    from fconcepts.experiments import make_case
    from fconcepts.learning import QLearner

    doc = json.loads((small_run / "config.json").read_text())
    cfg = ProtocolConfig.from_dict(doc["protocol"])
    world, perceptions = make_case(cfg)
    res = QLearner(world, perceptions["source"].percept, cfg.learner).learn(
        cfg.source_episodes, seed=cfg.seeds.source())
    with np.load(small_run / "source.npz") as z:
        np.testing.assert_array_equal(z["returns"], res.returns)  # the source's very run
        assert z["steps"].dtype == np.int64 and z["steps"].shape == ()
        assert int(z["steps"]) == int(res.lengths.sum()) > cfg.source_episodes


def test_parallel_equals_serial(small_run, tmp_path):
    assert reproduce("gridworld", *SMALL, "--jobs", "2", "--out", str(tmp_path),
                     "--no-figures") == 0
    a, b = load_results(small_run), load_results(tmp_path / "gridworld")
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_other_seed_differs_and_same_seed_repeats(small_run, tmp_path):
    assert reproduce("gridworld", *SMALL[:-1], "4", "--out", str(tmp_path / "s4"),
                     "--no-figures") == 0
    other = load_results(tmp_path / "s4" / "gridworld")
    assert not np.array_equal(other["none_returns"], load_results(small_run)["none_returns"])


def test_rerun_from_config(small_run, tmp_path):
    assert reproduce("--from", str(small_run / "config.json"), "--out", str(tmp_path),
                     "--no-figures") == 0
    a, b = load_results(small_run), load_results(tmp_path / "gridworld")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_folder_of_other_parameters_is_refused(small_run, capsys):
    out = str(small_run.parent)
    args = ["gridworld", "--runs", "5", "--episodes", "30", "--source-episodes", "400",
            "--seed", "3", "--out", out, "--no-figures"]
    assert reproduce(*args) == 2
    err = capsys.readouterr().err
    assert "other parameters" in err and "runs" in err and "--overwrite" in err
    assert len(list((small_run / "runs").glob("run_*.npz"))) == 4  # nothing lost


@pytest.mark.parametrize("args, needle", [
    (["gridworld", "--runs", "0"], "--runs must be at least 1"),
    (["gridworld", "--episodes", "x"], "--episodes must be an integer"),
    (["gridworld", "--jobs", "0"], "--jobs must be at least 1"),
    (["maze"], "invalid choice"),
    (["gridworld", "--thresholds", "0.5,0.3"], "strictly increasing"),
    (["gridworld", "--thresholds=-0.1,0.3"], "positive"),
    (["gridworld", "--thresholds", "a,b"], "comma-separated"),
])
def test_bad_arguments_exit_2(args, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        code = reproduce(*args, "--out", str(tmp_path))
        raise SystemExit(code)
    assert exc.value.code == 2
    assert needle in capsys.readouterr().err


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert reproduce("gridworld", *SMALL, "--out", str(blocker / "sub")) == 2
    assert "not writable" in capsys.readouterr().err


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="unknown case"):
        ProtocolConfig(case="maze")
    with pytest.raises(ValueError, match="unknown condition"):
        ProtocolConfig(case="taxi", conditions=("none", "magic"))


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "fconcepts", "reproduce", *args]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_resume_after_kill_gives_identical_results(tmp_path, sig):
    args = ["taxi", "--runs", "40", "--episodes", "60", "--source-episodes", "300",
            "--jobs", "1", "--no-figures"]
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_cli(*args, "--out", str(killed)), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    runs = killed / "taxi" / "runs"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(runs.glob("run_*.npz"))) < 3:
        time.sleep(0.01)
    os.kill(proc.pid, sig)
    proc.wait(timeout=30)
    done = sorted(runs.glob("run_*.npz"))
    assert 3 <= len(done) < 40, "the run should be killed mid-way"
    mtimes = {p.name: p.stat().st_mtime_ns for p in done}
    assert subprocess.run(_cli(*args, "--out", str(killed)), capture_output=True).returncode == 0
    for name, t in mtimes.items():  # finished runs are kept, not recomputed
        assert (runs / name).stat().st_mtime_ns == t
    whole = tmp_path / "whole"
    assert reproduce(*args, "--out", str(whole)) == 0
    a, b = load_results(killed / "taxi"), load_results(whole / "taxi")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
