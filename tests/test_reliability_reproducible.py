"""Reliability, reproducibility (issue 5): the same seed gives bit-identical outputs for any
number of jobs, another seed other outputs, every output folder records what produced it,
``--from`` reruns it, ``--overwrite`` replaces foreign results, and damaged run files are
recomputed, never trusted.

Extends ``test_reproduce.py`` (grid world, jobs 1 against 2) to both cases and 1, 2 and 3 jobs.
"""

import json
import logging
import shutil
import subprocess
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from fconcepts._version import __version__
from fconcepts.cli import main
from fconcepts.concept_files import load_hierarchy
from fconcepts.experiments import ProtocolConfig
from fconcepts.learning import LearnerConfig

TINY = ["--runs", "4", "--episodes", "20", "--source-episodes", "300", "--no-figures"]
CASES = ("gridworld", "taxi")


def reproduce(*args: str) -> int:
    return main(["reproduce", *args])


def npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def assert_same_npz(a: Path, b: Path) -> None:
    x, y = npz(a), npz(b)
    assert x.keys() == y.keys(), (a, b)
    for k in x:
        assert x[k].dtype == y[k].dtype, k
        np.testing.assert_array_equal(x[k], y[k], err_msg=f"{a.name}:{k}")


def assert_same_outputs(a: Path, b: Path) -> None:
    """Every numeric output of two case folders bit for bit (not the timing in report.md)."""
    for name in ("results.npz", "source.npz"):
        assert_same_npz(a / name, b / name)
    for name in ("curves.csv", "hierarchy.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    runs_a = sorted(p.name for p in (a / "runs").glob("run_*.npz"))
    assert runs_a == sorted(p.name for p in (b / "runs").glob("run_*.npz"))
    for name in runs_a:
        assert_same_npz(a / "runs" / name, b / "runs" / name)


@pytest.fixture(scope="module")
def by_jobs(tmp_path_factory):
    """Both cases, seed 3, run with 1, 2 and 3 jobs: {(case, jobs): case folder}."""
    out = {}
    for case in CASES:
        for jobs in (1, 2, 3):
            root = tmp_path_factory.mktemp(f"{case}-j{jobs}")
            assert reproduce(case, *TINY, "--seed", "3", "--jobs", str(jobs),
                             "--out", str(root)) == 0
            out[case, jobs] = root / case
    return out


@pytest.mark.parametrize("case", CASES)
def test_same_seed_bit_identical_for_1_2_3_jobs(by_jobs, case):
    # three separate invocations (serial, 2 and 3 processes): every output equal bit for bit
    assert_same_outputs(by_jobs[case, 1], by_jobs[case, 2])
    assert_same_outputs(by_jobs[case, 1], by_jobs[case, 3])
    res = npz(by_jobs[case, 1] / "results.npz")
    assert res["none_returns"].shape == (4, 20)
    assert len(list((by_jobs[case, 3] / "runs").glob("run_*.npz"))) == 4


@pytest.mark.parametrize("case", CASES)
def test_other_seed_gives_other_results(by_jobs, case, tmp_path):
    assert reproduce(case, *TINY, "--seed", "4", "--jobs", "1", "--out", str(tmp_path)) == 0
    mine, other = npz(by_jobs[case, 1] / "results.npz"), npz(tmp_path / case / "results.npz")
    for cond in ("none", "hierarchy"):
        assert not np.array_equal(mine[f"{cond}_returns"], other[f"{cond}_returns"]), cond
    # the source learned otherwise too
    assert not np.array_equal(npz(by_jobs[case, 1] / "source.npz")["Q"],
                              npz(tmp_path / case / "source.npz")["Q"])


@pytest.mark.parametrize("case", CASES)
def test_outputs_record_parameters_seed_and_versions(by_jobs, case):
    folder = by_jobs[case, 2]
    doc = json.loads((folder / "config.json").read_text())
    assert doc["format"] == "fconcepts.reproduce" and doc["version"] == 1
    protocol = doc["protocol"]
    # every parameter of the protocol and of the learner, the seed among them
    # (the case's world options sit beside the other parameters, in place of "options")
    assert set(protocol) == {f.name for f in fields(ProtocolConfig)} - {"options"} | set(
        ProtocolConfig(case=case).options)
    assert set(protocol["learner"]) == {f.name for f in fields(LearnerConfig)}
    assert protocol["seed"] == 3 and protocol["case"] == case and protocol["runs"] == 4
    assert ProtocolConfig.from_dict(protocol).to_dict() == protocol  # complete and exact
    v = doc["versions"]
    assert v["fconcepts"] == __version__ and v["numpy"] == np.__version__
    assert {"python", "numba", "llvmlite", "scipy", "gymnasium", "matplotlib"} <= set(v)
    assert isinstance(doc["command"], str)  # informative only: the protocol is what reruns
    # the concept file says which protocol built it, and with which version
    h = load_hierarchy(folder / "hierarchy.json")
    assert h.metadata["protocol"] == protocol and h.metadata["case"] == case
    assert h.metadata["fconcepts_version"] == __version__
    report = (folder / "report.md").read_text()
    assert "root seed 3" in report and "config.json" in report


def test_result_arrays_carry_their_config(by_jobs):
    folder = by_jobs["gridworld", 1]
    for name in ("results.npz", "source.npz"):
        stored = json.loads(str(npz(folder / name)["config_json"]))
        assert stored["protocol"] == json.loads((folder / "config.json").read_text())["protocol"]


def test_from_config_reruns_non_default_parameters(tmp_path):
    """Every flag reaches config.json: a rerun from it alone gives the same numbers."""
    flags = ["--alpha", "0.3", "--gamma", "0.8", "--tau-min", "0.5", "--tau-scale", "2",
             "--thresholds", "0.05,0.2,0.6", "--order", "shuffle", "--algorithm", "mbsas",
             "--concept-uncertainty", "spread+centre", "--action-values", "centre",
             "--max-steps", "300", "--noise", "0.05", "--rewards", "gymnasium", "--seed", "9"]
    first, second = tmp_path / "first", tmp_path / "second"
    assert reproduce("taxi", *TINY, *flags, "--jobs", "1", "--out", str(first)) == 0
    cfg = first / "taxi" / "config.json"
    protocol = json.loads(cfg.read_text())["protocol"]
    assert protocol["learner"]["alpha"] == 0.3 and protocol["learner"]["max_steps"] == 300
    assert protocol["thresholds"] == [0.05, 0.2, 0.6] and protocol["rewards"] == "gymnasium"
    assert reproduce("--from", str(cfg), "--out", str(second), "--jobs", "2",
                     "--no-figures") == 0
    assert json.loads((second / "taxi" / "config.json").read_text())["protocol"] == protocol
    assert_same_outputs(first / "taxi", second / "taxi")


def test_overwrite_replaces_results_of_other_parameters(by_jobs, tmp_path):
    folder = tmp_path / "gridworld"
    shutil.copytree(by_jobs["gridworld", 1], folder)
    assert len(list((folder / "runs").glob("run_*.npz"))) == 4
    new = ["--runs", "3", "--episodes", "20", "--source-episodes", "300", "--seed", "5",
           "--no-figures", "--jobs", "1"]
    assert reproduce("gridworld", *new, "--out", str(tmp_path)) == 2  # refused without it
    assert reproduce("gridworld", *new, "--out", str(tmp_path), "--overwrite") == 0
    assert sorted(p.name for p in (folder / "runs").iterdir()) == \
        ["run_00000.npz", "run_00001.npz", "run_00002.npz"]  # run 3 of the old is gone
    protocol = json.loads((folder / "config.json").read_text())["protocol"]
    assert protocol["runs"] == 3 and protocol["seed"] == 5
    fresh = tmp_path / "fresh"
    assert reproduce("gridworld", *new, "--out", str(fresh)) == 0
    assert_same_outputs(folder, fresh / "gridworld")  # nothing of the old results survives
    assert npz(folder / "results.npz")["none_returns"].shape == (3, 20)


def test_unreadable_config_in_folder_needs_overwrite(by_jobs, tmp_path, capsys):
    folder = tmp_path / "gridworld"
    shutil.copytree(by_jobs["gridworld", 1], folder)
    text = (folder / "config.json").read_text()
    (folder / "config.json").write_text(text[: len(text) // 2])  # truncated
    args = ["gridworld", *TINY, "--seed", "3", "--jobs", "1", "--out", str(tmp_path)]
    assert reproduce(*args) == 2
    err = capsys.readouterr().err
    assert "config.json is unreadable" in err and "--overwrite" in err
    assert reproduce(*args, "--overwrite") == 0
    assert_same_outputs(folder, by_jobs["gridworld", 1])


def test_results_without_config_are_refused(by_jobs, tmp_path, capsys):
    folder = tmp_path / "gridworld"
    shutil.copytree(by_jobs["gridworld", 1], folder)
    (folder / "config.json").unlink()
    # seed 4 now: the seed-3 run files must not be taken for its runs
    code = reproduce("gridworld", *TINY, "--seed", "4", "--jobs", "1", "--out", str(tmp_path))
    assert code == 2 and "no config.json" in capsys.readouterr().err


def test_overwrite_removes_old_outputs_at_once(by_jobs, tmp_path):
    from fconcepts.reproduce import prepare_folder

    folder = tmp_path / "gridworld"
    shutil.copytree(by_jobs["gridworld", 1], folder)
    new = ProtocolConfig(case="gridworld", runs=3, episodes=20, source_episodes=300, seed=5)
    prepare_folder(folder, new, overwrite=True)  # an interruption right after this point
    # must not leave the old results beside the new config.json
    assert not any((folder / n).exists() for n in ("results.npz", "curves.csv", "report.md"))
    assert not list((folder / "runs").glob("run_*.npz"))


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def test_damaged_run_files_are_recomputed_and_leftovers_ignored(by_jobs, tmp_path, caplog):
    good = by_jobs["gridworld", 1]
    folder = tmp_path / "gridworld"
    shutil.copytree(good, folder)
    runs = folder / "runs"
    (folder / "results.npz").unlink()
    # run 1 truncated, run 2 garbage, run 3 a valid archive missing an array
    data = (runs / "run_00001.npz").read_bytes()
    (runs / "run_00001.npz").write_bytes(data[: len(data) // 2])
    (runs / "run_00002.npz").write_bytes(b"PK\x03\x04 not really a zip")
    arrays = npz(runs / "run_00003.npz")
    np.savez(runs / "run_00003.npz", **dict(list(arrays.items())[1:]))
    # leftovers of a killed writer: a dead process's temporary files, one posing as run 0
    dead = _dead_pid()
    stale = [runs / f".run_00000.npz.{dead}.tmp", folder / f".results.npz.{dead}.tmp",
             folder / f".hierarchy.json.{dead}-k3j_2h1g.tmp"]
    for p in stale:
        p.write_bytes(data[:100])
    live = runs / ".run_00001.npz.1.tmp"  # pid 1 is alive: not ours to remove
    live.write_bytes(b"x")
    kept = (runs / "run_00000.npz").stat().st_mtime_ns
    with caplog.at_level(logging.WARNING, logger="fconcepts.runner"):
        assert reproduce("gridworld", *TINY, "--seed", "3", "--jobs", "2",
                         "--out", str(tmp_path)) == 0
    unreadable = [r for r in caplog.records if "unreadable" in r.getMessage()]
    assert sorted(r.args[0].name for r in unreadable) == \
        ["run_00001.npz", "run_00002.npz", "run_00003.npz"]
    assert (runs / "run_00000.npz").stat().st_mtime_ns == kept  # the intact run is reused
    assert_same_outputs(folder, good)  # the damaged ones recomputed to the very same numbers
    assert not any(p.exists() for p in stale) and live.exists()
