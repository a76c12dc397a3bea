"""A new world is its own module plus one registration: a small case defined here runs with
``reproduce`` and ``compare`` end to end, registered in-process and as ``module:name``; and
the results of earlier versions: an old config.json reruns with ``--from``, an old folder
(no provenance) and a folder of another layout are refused with a clear message and left
untouched."""

import json
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fconcepts import cases
from fconcepts.cli import main
from fconcepts.experiments import ProtocolConfig
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld

DATA = Path(__file__).with_name("data")
TINY = ["--runs", "3", "--episodes", "25", "--source-episodes", "300", "--jobs", "1"]


def corridor_case(length: int = 6, noise: float = 0.0, scale: float = 1.0):
    """A corridor of ``length`` cells, 2 actions (left, right); the right end pays +10 and ends
    the episode, every step costs 1. The source reads its cell; the target reads the distance
    to the goal and the cell's parity (another sensor, no aliasing)."""
    length = int(length)
    cells = np.arange(length)
    ns = np.stack([np.maximum(cells - 1, 0), np.minimum(cells + 1, length - 1)], axis=1)
    rw = np.full((length, 2), -1.0)
    te = np.zeros((length, 2), bool)
    rw[-1, 1], te[-1, 1] = 10.0, True
    rw *= scale
    start = np.r_[np.ones(length - 1), 0.0] / (length - 1)
    world = FiniteWorld.from_deterministic(ns, rw, te, start, noise=noise, name="corridor")
    source = Perception.from_readings(cells[:, None], name="source")
    target = Perception.from_readings(np.stack([length - 1 - cells, cells % 2], 1),
                                      name="target")
    return world, {"source": source, "target": target}


CASE = cases.Case(name="corridor", description="a corridor to the right end (test case)",
                  build=corridor_case,
                  options={"noise": cases.CaseOption("action noise", kind="float"),
                           "length": cases.CaseOption("cells", kind="int"),
                           "scale": cases.CaseOption("reward scale", kind="float")},
                  thresholds=(0.05, 0.2, 0.8), source_episodes=300,
                  action_names=("left", "right"))


def _results(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "results.npz") as z:
        return {k: z[k] for k in z.files}


def test_a_registered_case_runs_reproduce_and_compare(tmp_path, capsys):
    cases.register(CASE)
    assert "corridor" in cases.names()
    assert main(["reproduce", "corridor", *TINY, "--out", str(tmp_path / "r")]) == 0
    folder = tmp_path / "r" / "corridor"
    res = _results(folder)
    assert res["none_returns"].shape == (3, 25) and res["hierarchy_advised"][:, 0].min() > 0
    report = (folder / "report.md").read_text()
    assert "# corridor: reproduction" in report and "the paper: not reported" in report
    protocol = json.loads((folder / "config.json").read_text())["protocol"]
    assert protocol["case"] == "corridor" and protocol["noise"] == 0.0
    assert protocol["length"] == 6 and protocol["thresholds"] == [0.05, 0.2, 0.8]
    conds = "none,hierarchy,oracle-q,localisation"
    assert main(["compare", "corridor", *TINY, "--conditions", conds, "--no-figures",
                 "--option", "length=8", "--out", str(tmp_path / "c")]) == 0
    table = (tmp_path / "c" / "corridor" / "compare.md").read_text()
    for c in conds.split(","):
        assert f"| `{c}` |" in table
    assert _results(tmp_path / "c" / "corridor")["none_lengths"].shape == (3, 25)
    assert json.loads((tmp_path / "c" / "corridor" / "config.json").read_text()
                      )["protocol"]["length"] == 8
    capsys.readouterr()
    assert main(["worlds", "show", "corridor", "--state", "2"]) == 0
    shown = capsys.readouterr().out
    assert "world states: 6" in shown and "actions: 2 (left, right)" in shown
    assert "perception target: 6 ids" in shown
    cfg = ProtocolConfig(case="corridor", runs=3, episodes=25, source_episodes=300)
    assert cfg.options == {"noise": 0.0, "length": 6, "scale": 1.0}
    # an option the case lacks is an error naming the case and its options
    assert main(["reproduce", "corridor", *TINY, "--rewards", "paper",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "case 'corridor' takes no option rewards" in err and "noise, length" in err


def test_a_reward_scale_that_defeats_the_temperatures_is_warned_of(tmp_path, caplog):
    cases.register(CASE)
    args = ["reproduce", "corridor", *TINY, "--no-figures", "--conditions", "none"]
    with caplog.at_level("WARNING", logger="fconcepts"):
        assert main([*args, "--out", str(tmp_path / "a")]) == 0
        assert not [r for r in caplog.records if "corridor:" in r.getMessage()]
        assert main([*args, "--option", "scale=0.001", "--out", str(tmp_path / "b")]) == 0
    warned = [r.getMessage() for r in caplog.records if "corridor:" in r.getMessage()]
    assert len(warned) == 1 and "uniform" in warned[0], warned


def test_a_users_module_case_runs_by_module_name(tmp_path, monkeypatch):
    module = tmp_path / "my_corridors.py"
    module.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_user_case import CASE
        from dataclasses import replace
        LONG = replace(CASE, name="long-corridor", source_episodes=200)
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out"
    assert main(["reproduce", "my_corridors:LONG", "--runs", "3", "--episodes", "25",
                 "--jobs", "2", "--no-figures", "--out", str(out)]) == 0
    protocol = json.loads((out / "long-corridor" / "config.json").read_text())["protocol"]
    assert protocol["case"] == "my_corridors:LONG" and protocol["source_episodes"] == 200
    # --from resolves the module again and gives the same numbers
    again = tmp_path / "again"
    assert main(["reproduce", "--from", str(out / "long-corridor" / "config.json"),
                 "--no-figures", "--jobs", "1", "--out", str(again)]) == 0
    a, b = _results(out / "long-corridor"), _results(again / "long-corridor")
    assert all(np.array_equal(a[k], b[k]) for k in a if k != "config_json")


@pytest.mark.parametrize("name, words", [
    ("no_such_module_xyz:CASE", ["module 'no_such_module_xyz' not found"]),
    ("fconcepts.cases:NOPE", ["has no 'NOPE'"]),
    ("fconcepts.cases:BUILTIN", ["is not a fconcepts.cases.Case"]),
    ("maze", ["invalid choice: 'maze'"]),
])
def test_a_case_that_is_not_found_is_a_clear_error(name, words, capsys, tmp_path):
    assert main(["reproduce", name, *TINY, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words), err
    assert not list(tmp_path.rglob("*.npz"))


def test_an_old_config_reruns_and_its_folder_is_refused(tmp_path, capsys):
    """A config.json of the version before the registry (world options of every case at the
    top level) reruns with --from; a folder stamped by it (layout 1, no provenance) cannot be
    checked against this code, so it is refused, untouched, and --overwrite recomputes it."""
    old = DATA / "config_v1_taxi.json"
    args = ["reproduce", "--from", str(old), "--no-figures", "--jobs", "1",
            "--out", str(tmp_path)]
    assert main(args) == 0
    folder = tmp_path / "taxi"
    new = json.loads((folder / "config.json").read_text())["protocol"]
    old_protocol = json.loads(old.read_text())["protocol"]
    assert ProtocolConfig.from_dict(old_protocol).to_dict() == new
    assert new["noise"] == 0.1 and new["rewards"] == "paper" and "map" not in new
    fresh = _results(folder)
    # the folder as the old version left it: its config.json, run files without a stamp
    shutil.copy(old, folder / "config.json")
    for p in (folder / "runs").glob("run_*.npz"):
        with np.load(p) as z:
            arrays = {k: z[k] for k in z.files if k != "config_json"}
        np.savez(p, **arrays)
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "earlier fconcepts (layout 1)" in err[0] and \
        "--overwrite" in err[0] and "another --out" in err[0], err
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
    assert main([*args, "--overwrite"]) == 0
    assert json.loads((folder / "config.json").read_text())["layout"] == 2
    again = _results(folder)
    assert all(np.array_equal(fresh[k], again[k]) for k in fresh if k != "config_json")


def test_a_folder_of_another_layout_is_refused_and_untouched(tmp_path, capsys):
    args = ["reproduce", "gridworld", *TINY, "--no-figures", "--out", str(tmp_path)]
    assert main(args) == 0
    folder = tmp_path / "gridworld"
    doc = json.loads((folder / "config.json").read_text())
    assert doc["layout"] == 2
    doc["layout"] = 3
    (folder / "config.json").write_text(json.dumps(doc))
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "holds results in layout 3" in err and "--overwrite" in err
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
