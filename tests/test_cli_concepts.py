"""``fconcepts concepts build|show``: outputs, options, and clear exit-2 errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from fconcepts import concept_files
from fconcepts.cli import main

Q51 = np.array([[0.1, 0.3, -0.5], [-0.6, -0.3, -0.1], [0.3, 0.5, 0.1], [-0.1, 0.2, -0.3],
                [0.2, 0.7, -0.1]])
U51 = np.array([[0.05, 0.1, 0.07], [0.12, 0.19, 0.2], [0.1, 0.05, 0.05], [0.25, 0.2, 0.1],
                [0.1, 0.1, 0.3]])


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_example_build_and_show(tmp_path, capsys):
    out = tmp_path / "example.json"
    code, stdout, _ = run(capsys, "concepts", "build", "--example", "5.1", "--out", str(out))
    assert code == 0
    assert "5 points -> 3 levels" in stdout and "L1(eps 0.3): 3" in stdout
    assert "L3(eps 0.7): 2" in stdout
    h = concept_files.load(out)
    assert h.counts() == [3, 3, 2] and h.metadata["source"] == "example 5.1"
    code, stdout, _ = run(capsys, "concepts", "show", str(out))
    assert code == 0
    lines = stdout.splitlines()
    assert "5 states, 3 actions, H = 3 levels (thresholds 0.3, 0.5, 0.7)" in lines[0]
    assert lines[1] == ("concepts per level: level 1 (eps 0.3): 3, level 2 (eps 0.5): 3, "
                        "level 3 (eps 0.7): 2")
    assert lines[2] == "top concept: L3.0"
    tree = [ln for ln in lines if ln.lstrip().startswith("L")]
    assert tree[0].startswith("L3.0  weight 4  centre [0.158, 0.417, -0.173]")
    assert "action_values [0.067, 0.267, -0.418]  children: L2.0, L2.2" in tree[0]
    assert tree[1].startswith("    L2.0  weight 2")
    assert tree[2].startswith("        L1.0  weight 2") and tree[2].endswith("row 0, row 3")
    assert len(tree) == 2 + 3 + 3  # every concept once, top down
    code, stdout, _ = run(capsys, "concepts", "show", str(out), "--depth", "0")
    tree = [ln for ln in stdout.splitlines() if ln.lstrip().startswith("L")]
    assert [ln[:4] for ln in tree] == ["L3.0", "L3.1"]  # --depth 0: the top level only


def test_points_npz_json_and_options(tmp_path, capsys):
    npz = tmp_path / "p.npz"
    np.savez(npz, q=Q51, u=U51, weights=np.array([1.0, 2, 1, 1, 1]))
    out = tmp_path / "h.json"
    code, _, _ = run(capsys, "concepts", "build", "--points", str(npz), "--thresholds",
                     "0.3,0.5,0.7", "--out", str(out), "--algorithm", "mbsas",
                     "--action-values", "centre", "--concept-uncertainty", "spread+centre")
    assert code == 0
    h = concept_files.load(out)
    md = h.metadata
    assert (md["algorithm"], md["action_values"], md["concept_uncertainty"]) == \
        ("mbsas", "centre", "spread+centre")
    assert md["point_weights"] == "given" and h.levels[0].concepts[1].weight == 2.0
    pj = tmp_path / "p.json"
    pj.write_text(json.dumps({"q": Q51.tolist(), "u": U51.tolist()}))
    code, _, _ = run(capsys, "concepts", "build", "--points", str(pj), "--thresholds",
                     "0.3, 0.5,0.7", "--out", str(out))
    assert code == 0 and concept_files.load(out).counts() == [3, 3, 2]
    # seeded shuffles are reproducible
    texts = []
    for _ in range(2):
        code, _, _ = run(capsys, "concepts", "build", "--points", str(npz), "--thresholds",
                         "0.3,0.5", "--order", "shuffle", "--seed", "4", "--out", str(out))
        texts.append(out.read_text())
    assert code == 0 and texts[0] == texts[1] and '"seed": 4' in texts[0]


def test_q_table(tmp_path, capsys):
    rng = np.random.default_rng(0)
    Q, U, C = rng.normal(size=(30, 4)), rng.random((30, 4)), rng.integers(1, 5, (30, 4))
    C[[2, 9]] = 0
    Q[4] = 0.0
    t = tmp_path / "t.npz"
    np.savez(t, Q=Q, U=U, C=C)
    out = tmp_path / "h.json"
    code, stdout, _ = run(capsys, "concepts", "build", "--q-table", str(t), "--thresholds",
                          "0.2,0.6,1.2", "--out", str(out), "--skip-unmerged")
    assert code == 0
    assert "30 states, 3 dropped (no visited action or ||Q_s|| = 0), 27 functional points" \
        in stdout
    h = concept_files.load(out)
    states = sorted(s for c in h.levels[0].concepts for s in c.states.tolist())
    assert states == sorted(set(range(30)) - {2, 4, 9})
    assert h.metadata["n_dropped"] == 3 and h.metadata["skip_unmerged"] is True


def bad_inputs(tmp_path):
    p = tmp_path
    np.savez(p / "missing_u.npz", q=Q51)
    np.savez(p / "shape.npz", q=Q51, u=U51[:, :2])
    np.savez(p / "nan.npz", q=np.where(Q51 > 0.6, np.nan, Q51), u=U51)
    np.savez(p / "neg.npz", q=Q51, u=-U51)
    np.savez(p / "weights.npz", q=Q51, u=U51, weights=np.ones(3))
    np.savez(p / "qt.npz", Q=Q51, U=U51)
    np.save(p / "single.npy", Q51)
    (p / "text.npz").write_text("hello")
    (p / "corrupt.json").write_text('{"format": "fconcepts.hierarchy", "vers')
    return p


@pytest.mark.parametrize("argv, words", [
    (["--points", "{p}/nope.npz", "--thresholds", "0.3"], "nope.npz: no such file"),
    (["--points", "{p}/missing_u.npz", "--thresholds", "0.3"], "missing array 'u'"),
    (["--points", "{p}/shape.npz", "--thresholds", "0.3"], "q and u must have the same shape"),
    (["--points", "{p}/nan.npz", "--thresholds", "0.3"], "nan.npz: q must be finite"),
    (["--points", "{p}/neg.npz", "--thresholds", "0.3"], "neg.npz: u must be >= 0"),
    (["--points", "{p}/weights.npz", "--thresholds", "0.3"], "weights must have shape"),
    (["--points", "{p}/text.npz", "--thresholds", "0.3"], "not a readable .npz"),
    (["--points", "{p}/single.npy", "--thresholds", "0.3"], "not an .npz archive"),
    (["--q-table", "{p}/qt.npz", "--thresholds", "0.3"], "missing array 'C'"),
    (["--points", "{p}/shape.npz"], "--thresholds is required"),
    (["--example", "5.1", "--thresholds", "0.5,0.3"], "strictly increasing"),
    (["--example", "5.1", "--thresholds", "0.3,x"], "comma-separated numbers"),
    (["--example", "5.1", "--seed", "-2", "--order", "shuffle"], "seed must be"),
    (["--example", "5.1", "--max-clusters", "0"], "max_clusters must be"),
])
def test_build_errors(tmp_path, capsys, argv, words):
    p = bad_inputs(tmp_path)
    argv = [a.format(p=p) for a in argv]
    code, stdout, stderr = run(capsys, "concepts", "build", *argv, "--out", str(p / "o.json"))
    assert code == 2
    assert stderr.startswith("fconcepts: error: ") and words in stderr
    assert "Traceback" not in stderr and not (p / "o.json").exists()


@pytest.mark.parametrize("name, words", [
    ("corrupt.json", "not valid JSON (truncated or corrupt?)"), ("nope.json", "no such file"),
])
def test_show_errors(tmp_path, capsys, name, words):
    p = bad_inputs(tmp_path)
    code, _, stderr = run(capsys, "concepts", "show", str(p / name))
    assert code == 2 and words in stderr and "Traceback" not in stderr


def test_subprocess(tmp_path):
    out = tmp_path / "example.json"
    ok = subprocess.run([sys.executable, "-m", "fconcepts", "concepts", "build", "--example",
                         "5.1", "--out", str(out)], capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr
    show = subprocess.run([sys.executable, "-m", "fconcepts", "concepts", "show", str(out)],
                          capture_output=True, text=True, check=False)
    assert show.returncode == 0 and "top concept: L3.0" in show.stdout
    (tmp_path / "bad.json").write_text(out.read_text().replace('"version": 1', '"version": 9'))
    bad = subprocess.run([sys.executable, "-m", "fconcepts", "concepts", "show",
                          str(tmp_path / "bad.json")], capture_output=True, text=True,
                         check=False)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "bad.json: version: is 9; this fconcepts reads version 1" in bad.stderr
