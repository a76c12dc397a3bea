"""Reliability, bad input (issue 5): every user-facing input is validated; the CLI answers a
bad one with one line ``fconcepts: error: ...`` naming the field and the fix (argparse's own
errors: its usage, then one ``error:`` line), exit code 2, and never a traceback.

Extends ``test_reproduce.py::test_bad_arguments_exit_2``, ``test_cli_concepts.py`` and
``test_worlds_cli.py``; the last tests run a real ``python -m fconcepts`` subprocess.
"""

import errno
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from fconcepts.cli import main
from fconcepts.worlds import gridworld as gw

TINY = ["--runs", "2", "--episodes", "5", "--source-episodes", "300", "--no-figures",
        "--jobs", "1"]


def cli(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's errors
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def assert_clear_error(code: int, err: str, *words: str) -> str:
    """Exit 2, no traceback, the words on the last line, which is an error line; an error of
    ours (not argparse's) is the only line. Returns that line."""
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    last = lines[-1]
    assert "error:" in last, err
    for w in words:
        assert w in last, (w, last)
    if last.startswith("fconcepts: error: "):
        assert len(lines) == 1, err
    else:
        assert lines[0].startswith("usage: fconcepts"), err
    return last


# ---- protocol flags: reproduce and compare ------------------------------------------------------

PROTOCOL_ERRORS = [
    (["gridworld", "--thresholds", "0,0.5"], ["thresholds must be positive"]),
    (["gridworld", "--thresholds", "nan,0.5"], ["thresholds must be positive"]),
    (["gridworld", "--thresholds", "0.5,0.5"], ["thresholds must be strictly increasing"]),
    (["all", "--thresholds", "0.1,0.2"], ["--thresholds"]),
    (["gridworld", "--alpha", "0"], ["alpha must lie in (0, 1]", "got 0.0"]),
    (["gridworld", "--alpha", "1.5"], ["alpha must lie in (0, 1]"]),
    (["gridworld", "--alpha", "nan"], ["--alpha must be finite"]),
    (["gridworld", "--alpha", "x"], ["--alpha must be a number"]),
    (["gridworld", "--gamma=-0.1"], ["gamma must lie in [0, 1]"]),
    (["gridworld", "--gamma", "1.01"], ["gamma must lie in [0, 1]"]),
    (["gridworld", "--tau-min", "0", "--tau-scale", "0"], ["tau must stay positive"]),
    (["gridworld", "--tau-min=-1"], ["tau_min must be >= 0"]),
    (["gridworld", "--tau-scale=-2"], ["tau_scale must be >= 0"]),
    (["gridworld", "--tau-min", "0"], ["tau_min > 0", "decays to 0"]),
    (["gridworld", "--U0", "0"], ["U0 must be > 0"]),
    (["gridworld", "--K=-1"], ["K must be >= 0"]),
    (["gridworld", "--noise", "1"], ["noise must lie in [0, 1)"]),
    (["gridworld", "--seed=-1"], ["seed must be a non-negative integer"]),
    (["gridworld", "--episodes", "0"], ["--episodes must be at least 1"]),
    (["gridworld", "--source-episodes", "0"], ["--source-episodes must be at least 1"]),
    (["gridworld", "--runs", "2.5"], ["--runs must be an integer"]),
    (["gridworld", "--jobs=-1"], ["--jobs must be at least 1"]),
    (["gridworld", "--max-steps", "0"], ["--max-steps must be at least 1"]),
    (["gridworld", "--conditions", "none,magic"], ["unknown condition", "magic"]),
    ([], ["name a case"]),
    (["maze"], ["invalid choice: 'maze'"]),
]


@pytest.mark.parametrize("command", ["reproduce", "compare"])
@pytest.mark.parametrize("argv, words", PROTOCOL_ERRORS)
def test_protocol_flags(capsys, tmp_path, command, argv, words):
    code, _, err = cli(capsys, command, *argv, "--out", str(tmp_path / "out"))
    assert_clear_error(code, err, *words)
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").rglob("run_*.npz"))


def test_transfer_temperature(capsys, tmp_path):
    code, _, err = cli(capsys, "reproduce", "gridworld", *TINY, "--transfer-tau", "0",
                       "--out", str(tmp_path))
    assert_clear_error(code, err, "transfer tau must be positive")


def test_empty_conditions(capsys, tmp_path):
    code, _, err = cli(capsys, "reproduce", "gridworld", "--conditions", ",",
                       "--out", str(tmp_path))
    assert_clear_error(code, err, "at least one condition")


# ---- map files: reproduce and worlds show ------------------------------------------------------

MAPS = [
    ("..G\n..\n", ["ragged: row 1 has 2 cells, row 0 has 3"]),
    ("...\n...\n", ["has no goal", "mark exactly one cell 'G'"]),
    ("..G\n.x.\n", ["row 1, column 1: unknown character 'x'", "use '#' obstacle"]),
    ("..#G\n...#\n", ["goal at (row, col) = (0, 3) is enclosed", "open one of its neighbours"]),
    ("G.G\n...\n", ["2 goals"]),
    ("\n\n", ["is empty"]),
]


@pytest.mark.parametrize("command", [["reproduce", "gridworld", *TINY],
                                     ["worlds", "show", "gridworld"]], ids=["reproduce", "worlds"])
@pytest.mark.parametrize("text, words", MAPS)
def test_malformed_map_files(capsys, tmp_path, command, text, words):
    bad = tmp_path / "bad.txt"
    bad.write_text(text)
    code, out, err = cli(capsys, *command, "--map", str(bad), "--out", str(tmp_path / "o")) \
        if command[0] == "reproduce" else cli(capsys, *command, "--map", str(bad))
    assert_clear_error(code, err, "bad.txt", *words)


@pytest.mark.parametrize("command", [["reproduce", "gridworld", *TINY],
                                     ["worlds", "show", "gridworld"]], ids=["reproduce", "worlds"])
def test_unreadable_map_files(capsys, tmp_path, command):
    binary = tmp_path / "bin.txt"
    binary.write_bytes(b"\xff\xfe..G")
    for i, (path, words) in enumerate(((binary, "cannot be read as UTF-8"),
                                       (tmp_path / "nope", "not found"),
                                       (tmp_path, "cannot be read"))):
        extra = ["--out", str(tmp_path / f"o{i}")] if command[0] == "reproduce" else []
        code, _, err = cli(capsys, *command, "--map", str(path), *extra)
        assert_clear_error(code, err, words)


# ---- points and Q-table files: concepts build ---------------------------------------------------

Q = np.array([[0.1, 0.3, -0.5], [-0.6, -0.3, -0.1], [0.3, 0.5, 0.1]])
U = np.array([[0.05, 0.1, 0.07], [0.12, 0.19, 0.2], [0.1, 0.05, 0.05]])
C = np.ones((3, 3), np.int64)


def _npz(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


def _corrupt(path: Path, how: str) -> Path:
    _npz(path, q=Q, u=U)
    data = bytearray(path.read_bytes())
    if how == "truncated":
        data = data[: len(data) // 2]
    elif how == "flipped":  # a byte of q's array data: the zip CRC no longer matches
        i = data.index(b"\x9a\x99\x99\x99\x99\x99\xb9?")  # 0.1 as float64
        data[i] ^= 0xFF
    elif how == "header":  # the .npy header of q garbled
        i = data.index(b"{'descr'")
        data[i: i + 8] = b"{'dxxxx'"
    path.write_bytes(bytes(data))
    return path


POINT_FILES = [
    ("q-inf", lambda p: _npz(p, q=np.where(Q > 0.2, np.inf, Q), u=U), "--points",
     ["q must be finite", "NaN/inf"]),
    ("u-nan", lambda p: _npz(p, q=Q, u=np.where(U > 0.1, np.nan, U)), "--points",
     ["u must be finite"]),
    ("huge", lambda p: _npz(p, q=Q * 1e200, u=U), "--points", ["beyond 1e+100", "rescale"]),
    ("3d", lambda p: _npz(p, q=Q[None], u=U[None]), "--points",
     ["q must be 2-d of shape (n_points, n_actions)"]),
    ("1d", lambda p: _npz(p, q=Q[0], u=U[0]), "--points", ["q must be 2-d"]),
    ("empty", lambda p: _npz(p, q=np.zeros((0, 3)), u=np.zeros((0, 3))), "--points",
     ["at least one row"]),
    ("complex", lambda p: _npz(p, q=Q + 1j, u=U), "--points", ["complex"]),
    ("text", lambda p: _npz(p, q=np.array([["a", "b"]]), u=U), "--points",
     ["q must be a numeric array"]),
    ("object", lambda p: _npz(p, q=np.array([[1.0], None], dtype=object), u=U), "--points",
     ["not a readable .npz archive"]),
    ("weights-neg", lambda p: _npz(p, q=Q, u=U, weights=-np.ones(3)), "--points",
     ["weights must be positive"]),
    ("weights-nan", lambda p: _npz(p, q=Q, u=U, weights=np.array([1, np.nan, 1])), "--points",
     ["weights must be finite"]),
    ("truncated", lambda p: _corrupt(p, "truncated"), "--points",
     ["not a readable .npz archive", "truncated or corrupt"]),
    ("flipped", lambda p: _corrupt(p, "flipped"), "--points",
     ["not a readable .npz archive"]),
    ("header", lambda p: _corrupt(p, "header"), "--points", ["not a readable .npz archive"]),
    ("qt-nan", lambda p: _npz(p, Q=np.where(Q > 0.2, np.nan, Q), U=U, C=C), "--q-table",
     ["Q must be finite"]),
    ("qt-neg-u", lambda p: _npz(p, Q=Q, U=-U, C=C), "--q-table",
     ["U must be >= 0", "negative entries"]),
    ("qt-neg-c", lambda p: _npz(p, Q=Q, U=U, C=-C), "--q-table", ["C must be >= 0"]),
    ("qt-shape", lambda p: _npz(p, Q=Q, U=U[:2], C=C), "--q-table",
     ["Q, U and C must have the same shape"]),
    ("qt-unvisited", lambda p: _npz(p, Q=Q, U=U, C=0 * C), "--q-table",
     ["no functional point", "learn longer"]),
    ("qt-inf", lambda p: _npz(p, Q=Q, U=np.full_like(U, np.inf), C=C), "--q-table",
     ["U must be finite"]),
]


@pytest.mark.parametrize("name, make, flag, words", POINT_FILES, ids=[c[0] for c in POINT_FILES])
def test_bad_point_and_qtable_files(capsys, tmp_path, name, make, flag, words):
    path = make(tmp_path / f"{name}.npz")
    out = tmp_path / "h.json"
    code, _, err = cli(capsys, "concepts", "build", flag, str(path), "--thresholds", "0.3,0.6",
                       "--out", str(out))
    assert_clear_error(code, err, f"{name}.npz", *words)
    assert not out.exists()


@pytest.mark.parametrize("text, words", [
    ('{"q": [[0.1, NaN]], "u": [[0, 0]]}', ["q must be finite"]),
    ('{"q": [[0.1, 0.2]], "u": [[0, -1]]}', ["u must be >= 0"]),
    ('{"q": [[0.1, 0.2], [0.3]], "u": [[0, 0], [0]]}', ["q must be a numeric array"]),
    ('{"q": [[0.1, 0.2]], "u": [[0, 0]]', ["not valid JSON", "truncated or corrupt"]),
    ('[[0.1, 0.2]]', ["expected a JSON object with keys q, u"]),
    ('{"q": [[1e999]], "u": [[0]]}', ["q must be finite"]),
    ('{"q": [[' + "9" * 400 + ']], "u": [[0]]}', ["q must be a numeric array"]),
    ("[" * 100000, ["not valid JSON"]),
])
def test_bad_json_points(capsys, tmp_path, text, words):
    path = tmp_path / "p.json"
    path.write_text(text)
    code, _, err = cli(capsys, "concepts", "build", "--points", str(path), "--thresholds",
                       "0.3", "--out", str(tmp_path / "h.json"))
    assert_clear_error(code, err, "p.json", *words)


# ---- concept files given to reproduce ------------------------------------------------------------


@pytest.fixture(scope="module")
def example_file(tmp_path_factory):
    """The paper's Example 5.1 hierarchy: 3 actions, like the grid world's agents."""
    path = tmp_path_factory.mktemp("concepts") / "example.json"
    assert main(["concepts", "build", "--example", "5.1", "--out", str(path)]) == 0
    return path


def _variant(src: Path, dst: Path, how: str) -> Path:
    text = src.read_text()
    if how == "version":
        text = text.replace('"version": 1', '"version": 2')
    elif how == "format":
        text = json.dumps({"format": "fconcepts.reproduce", "version": 1, "protocol": {}})
    elif how == "truncated":
        text = text[: len(text) // 3]
    elif how == "nan":
        text = text.replace('"center_q": [', '"center_q": [NaN, ', 1)
    dst.write_text(text)
    return dst


@pytest.mark.parametrize("how, case, words", [
    ("same", "taxi", ["has 3 actions", "the taxi world 6",
                      "use a concept file of this world's agents"]),
    ("version", "gridworld", ["version: is 2; this fconcepts reads version 1"]),
    ("format", "gridworld", ["format: is 'fconcepts.reproduce': not an fconcepts hierarchy"]),
    ("truncated", "gridworld", ["not valid JSON (truncated or corrupt?)"]),
    ("nan", "gridworld", ["NaN is not allowed"]),
    ("missing", "gridworld", ["no such file"]),
])
def test_bad_concept_files_for_reproduce(capsys, tmp_path, example_file, how, case, words):
    path = tmp_path / "missing.json" if how == "missing" else \
        _variant(example_file, tmp_path / f"{how}.json", how)
    code, _, err = cli(capsys, "reproduce", case, *TINY, "--concepts", str(path),
                       "--out", str(tmp_path / "out"))
    assert_clear_error(code, err, path.name, *words)
    assert not list((tmp_path / "out").rglob("run_*.npz"))


def test_failed_start_does_not_block_the_corrected_command(capsys, tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("...\n...\n")
    out = tmp_path / "out"
    code, _, err = cli(capsys, "reproduce", "gridworld", *TINY, "--map", str(bad),
                       "--out", str(out))
    assert_clear_error(code, err, "has no goal")
    # the user fixes the command; nothing was computed, so nothing is there to protect
    code, _, err = cli(capsys, "reproduce", "gridworld", *TINY, "--out", str(out))
    assert code == 0, err


# ---- --from config files -------------------------------------------------------------------------

GOOD = {"format": "fconcepts.reproduce", "version": 1,
        "protocol": {"case": "gridworld", "runs": 2, "episodes": 5, "source_episodes": 300}}


def _config(tmp_path: Path, doc: object | None, text: str | None = None) -> Path:
    path = tmp_path / "config.json"
    path.write_text(text if text is not None else json.dumps(doc))
    return path


@pytest.mark.parametrize("doc, text, words", [
    (None, json.dumps(GOOD)[:40], ["is not valid JSON"]),
    (None, "\x00\x01garbage", ["is not valid JSON"]),
    ({**GOOD, "format": "fconcepts.hierarchy"}, None, ["not an fconcepts reproduce config"]),
    ({**GOOD, "version": 9}, None, ["unsupported config version 9"]),
    ({**GOOD, "protocol": {"runs": 2}}, None, ["malformed protocol"]),
    ({**GOOD, "protocol": {**GOOD["protocol"], "colour": 1}}, None,
     ["unknown protocol parameter(s) ['colour']"]),
    ({**GOOD, "protocol": {**GOOD["protocol"], "runs": 0}}, None, ["runs must be an integer >= 1"]),
    ({**GOOD, "protocol": {**GOOD["protocol"], "learner": {"alpha": 2}}}, None,
     ["alpha must lie in (0, 1]"]),
])
def test_bad_from_config(capsys, tmp_path, doc, text, words):
    path = _config(tmp_path, doc, text)
    code, _, err = cli(capsys, "reproduce", "--from", str(path), "--out", str(tmp_path / "o"),
                       "--no-figures")
    assert_clear_error(code, err, *words)


def test_from_config_missing_or_a_folder(capsys, tmp_path):
    code, _, err = cli(capsys, "reproduce", "--from", str(tmp_path / "nope.json"))
    assert_clear_error(code, err, "nope.json not found")
    code, _, err = cli(capsys, "reproduce", "--from", str(tmp_path))
    assert_clear_error(code, err, str(tmp_path), "Is a directory")


@pytest.mark.parametrize("protocol", [{**GOOD["protocol"], "thresholds": ["a"]}, "gridworld"])
def test_from_config_wrong_types(capsys, tmp_path, protocol):
    path = _config(tmp_path, {**GOOD, "protocol": protocol})
    code, _, err = cli(capsys, "reproduce", "--from", str(path), "--out", str(tmp_path / "o"))
    assert_clear_error(code, err, "config.json")


# ---- outputs that cannot be written --------------------------------------------------------------


def test_unwritable_outputs(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    code, _, err = cli(capsys, "concepts", "build", "--example", "5.1",
                       "--out", str(blocker / "h.json"))
    assert_clear_error(code, err, "is a file, not a folder")
    code, _, err = cli(capsys, "concepts", "build", "--example", "5.1", "--out", str(tmp_path))
    assert_clear_error(code, err, "is a folder; give a file name")
    code, _, err = cli(capsys, "worlds", "show", "taxi", "--png", str(blocker / "x.png"))
    assert_clear_error(code, err, "--png", "is a file, not a folder")
    code, _, err = cli(capsys, "compare", "gridworld", *TINY, "--out", str(blocker / "sub"))
    assert_clear_error(code, err, "is not writable", "choose another with --out")
    assert blocker.read_text() == "a file, not a folder"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders anyway; "
                                              "the failing write is simulated below instead")
def test_read_only_output_folder(capsys, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, _, err = cli(capsys, "reproduce", "gridworld", *TINY, "--out", str(ro))
        assert_clear_error(code, err, "is not writable")
        code, _, err = cli(capsys, "concepts", "build", "--example", "5.1",
                           "--out", str(ro / "h.json"))
        assert_clear_error(code, err, "cannot write the concept file")
    finally:
        ro.chmod(0o700)


def test_failing_writes_are_one_line_errors(capsys, tmp_path, monkeypatch):
    """A write refused by the system (permissions, a full disk) is exit 2 with the path."""
    def refuse(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", kwargs.get("dir"))

    with monkeypatch.context() as m:
        m.setattr(tempfile, "mkstemp", refuse)
        code, _, err = cli(capsys, "concepts", "build", "--example", "5.1",
                           "--out", str(tmp_path / "h.json"))
    assert_clear_error(code, err, "h.json: cannot write the concept file (Permission denied)")
    assert os.listdir(tmp_path) == []

    import fconcepts.reproduce as rep

    def full(path, arrays):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(rep, "atomic_savez", full)
    code, _, err = cli(capsys, "reproduce", "gridworld", *TINY, "--out", str(tmp_path / "o"))
    assert_clear_error(code, err, "source.npz: No space left on device", "check the path")


# ---- the learner's NaN/inf check reaches the user --------------------------------------------


def test_learner_overflow_is_a_clear_error(capsys, caplog, tmp_path, monkeypatch):
    huge = gw.GridRewards(step=-1e308, bump=-1e308, goal=1e308)
    monkeypatch.setattr(gw, "GridRewards", lambda: huge)
    code, _, err = cli(capsys, "reproduce", "gridworld", *TINY, "--out", str(tmp_path))
    assert_clear_error(code, err, "Q became NaN or infinite", "rescale the rewards")
    assert not [r for r in caplog.records if r.exc_info]
    code, _, err = cli(capsys, "-v", "reproduce", "gridworld", *TINY, "--out", str(tmp_path))
    assert_clear_error(code, err, "Q became NaN or infinite")
    # -v adds the traceback, as a log record, for a bug report
    assert [r for r in caplog.records if r.exc_info and r.exc_info[0] is FloatingPointError]


# ---- the same through a real process ------------------------------------------------------------


@pytest.mark.parametrize("argv, words", [
    (["reproduce", "gridworld", "--alpha", "1.5"], "alpha must lie in (0, 1], got 1.5"),
    (["worlds", "show", "gridworld", "--map", "{nogoal}"], "has no goal"),
    (["concepts", "build", "--points", "{truncated}", "--thresholds", "0.3", "--out", "{h}"],
     "truncated or corrupt"),
    (["reproduce", "--from", "{config}"], "is not valid JSON"),
])
def test_subprocess_errors(tmp_path, argv, words):
    (tmp_path / "nogoal.txt").write_text("...\n...\n")
    _corrupt(tmp_path / "t.npz", "truncated")
    (tmp_path / "config.json").write_text('{"format": "fconcepts.repro')
    subst = {"{nogoal}": tmp_path / "nogoal.txt", "{truncated}": tmp_path / "t.npz",
             "{h}": tmp_path / "h.json", "{config}": tmp_path / "config.json"}
    argv = [str(subst.get(a, a)) for a in argv]
    proc = subprocess.run([sys.executable, "-m", "fconcepts", *argv], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("fconcepts: error: ") and words in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "results").exists()  # refused before any output was made
