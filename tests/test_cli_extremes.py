"""Every bad input a clear error (issue 12, part 6): the number flags of the experiment
commands fed extreme values, sizes beyond this machine's memory, integers beyond the kernels'
64 bits, and input files that exist but are not array files.

The flags are enumerated from the parsers (each number flag's ``type`` says its kind, see
``cli_protocol.number_type``), so a new field of ``ProtocolConfig``, ``LearnerConfig`` or
``ConditionParams`` is fed extreme values without touching this file. ``--dry-run`` checks
everything there is to check before any work (flags, configuration, case, sizes) and runs
nothing, which keeps the property test fast.
"""

import argparse
import contextlib
import dataclasses
import io
import typing
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts.cli import build_parser, main
from fconcepts.cli_protocol import INT64_MAX, JOBS_PER_CORE, memory_needed, physical_memory
from fconcepts.conditions import CONDITIONS
from fconcepts.conditions_base import ConditionParams
from fconcepts.experiments import ProtocolConfig
from fconcepts.learning import LearnerConfig

COMMANDS = ("reproduce", "compare", "sensitivity")
INTS = ["0", "-1", "1", "2", str(2**31), str(2**62), str(INT64_MAX), str(2**63), str(2**64),
        str(10**20), "9" * 400]
FLOATS = ["nan", "-nan", "inf", "-inf", "1e308", "-1e308", "1e309", "1e-308", "-1e-300",
          "5e-324", "-0.0", "0.5", "1e20"]
VALUES = INTS + FLOATS


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse's errors
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def assert_clear_error(code: int, err: str) -> str:
    """Exit 2, no traceback, the last line an error line; ours is the only line, argparse's
    follows its usage. Returns the error line."""
    assert code == 2, err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert "error:" in lines[-1], err
    if lines[-1].startswith("fconcepts: error: "):
        assert len(lines) == 1, err
    else:
        assert lines[0].startswith("usage: fconcepts"), err
    return lines[-1]


def subparser(command: str) -> argparse.ArgumentParser:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


def number_flags(command: str) -> dict[str, type]:
    """Every flag of ``command`` that reads a number or a list of numbers, with its kind."""
    out = {}
    for a in subparser(command)._actions:
        kind = getattr(a.type, "kind", None)
        if a.option_strings and (kind in (int, float) or
                                 (kind is tuple and a.type.item is float)):
            out[a.option_strings[-1]] = kind
    return out


FLAGS = {c: number_flags(c) for c in COMMANDS}


@pytest.mark.parametrize("command", COMMANDS)
def test_every_number_field_is_a_flag_of_a_known_kind(command):
    """The enumeration is complete: every int and float field (and float list) of the three
    configuration classes is a flag found above, and no flag parses numbers another way."""
    flags = FLAGS[command]
    for cls in (ProtocolConfig, LearnerConfig, ConditionParams):
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            hint = hints[f.name]
            args = typing.get_args(hint)
            numeric = hint in (int, float) or (args and args[0] in (int, float)
                                               and type(None) in args) \
                or (typing.get_origin(hint) is tuple and args[0] is float)
            if numeric:
                assert "--" + f.name.replace("_", "-") in flags, f.name
    assert {"--jobs", "--runs", "--episodes", "--max-steps", "--alpha", "--thresholds",
            "--noise"} <= set(flags)
    if command == "compare":
        assert "--resamples" in flags
    for a in subparser(command)._actions:
        assert a.type not in (int, float), f"{a.option_strings} parses with plain {a.type}"


def flag_values(command):
    flags = sorted(FLAGS[command])
    value = st.sampled_from(VALUES)
    lists = st.one_of(value, st.builds(lambda v: f"0.1,{v}", value),
                      st.builds(lambda v: f"{v},0.9", value))
    pair = st.sampled_from(flags).flatmap(
        lambda f: st.tuples(st.just(f), lists if FLAGS[command][f] is tuple else value))
    return st.lists(pair, min_size=1, max_size=3, unique_by=lambda p: p[0])


@st.composite
def invocations(draw):
    command = draw(st.sampled_from(COMMANDS))
    case = draw(st.sampled_from(["gridworld", "taxi"]))
    return command, case, draw(flag_values(command))


def spellings(flag: str) -> set[str]:
    name = flag[2:]
    return {flag, name, name.replace("-", "_"), name.replace("-", " ")}


@settings(max_examples=300, deadline=None)
@given(invocations())
def test_extreme_values_are_refused_clearly_or_accepted(tmp_path_factory, invocation):
    command, case, pairs = invocation
    out = tmp_path_factory.getbasetemp() / "extremes-out"
    code, stdout, err = run(command, case, *(f"{f}={v}" for f, v in pairs), "--dry-run",
                            "--out", str(out))
    assert not out.exists()  # before any work: nothing written
    if code == 0:
        assert "Traceback" not in err
        assert "nothing run (--dry-run)" in stdout
        return
    line = assert_clear_error(code, err)
    # the error names one of the flags given (the flag, its field, or its words)
    assert any(s in line for f, _ in pairs for s in spellings(f)), (pairs, line)


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e309"])
def test_float_flags_refuse_nan_and_infinity(command, value, tmp_path):
    floats = [f for f, kind in FLAGS[command].items() if kind in (float, tuple)]
    assert {"--alpha", "--gamma", "--tau-min", "--thresholds", "--noise"} <= set(floats)
    for flag in floats:
        code, _, err = run(command, "gridworld", f"{flag}={value}", "--dry-run",
                           "--out", str(tmp_path / "o"))
        line = assert_clear_error(code, err)
        assert "finite" in line or "positive" in line, (flag, line)
        assert not (tmp_path / "o").exists()


# ---- sizes and 64-bit integers: the issue's cases -----------------------------------------------

@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("flag, words", [
    ("--episodes", ["episodes", "per-run arrays", "more than this machine's memory of",
                    "lower --runs, --episodes"]),
    ("--runs", ["100000000000000000000 runs", "more than this machine's memory of",
                "--runs"]),
    ("--source-episodes", ["source episodes", "lower --source-episodes"]),
    ("--greedy-episodes", ["greedy roll-outs", "lower --greedy-episodes"]),
])
def test_sizes_beyond_memory_are_refused_before_any_work(command, flag, words, tmp_path):
    if physical_memory() is None:
        pytest.skip("this system does not say how much memory it has")
    code, out, err = run(command, "gridworld", flag, "100000000000000000000",
                         "--out", str(tmp_path / "o"))  # a real invocation, no --dry-run
    line = assert_clear_error(code, err)
    assert line.startswith("fconcepts: error: gridworld: ")
    for w in words:
        assert w in line, (w, line)
    assert "GiB" in line
    assert not (tmp_path / "o").exists()


def test_the_issue_example_names_the_limit(tmp_path):
    code, _, err = run("compare", "gridworld", "--episodes", "100000000000000000000",
                       "--out", str(tmp_path / "o"))
    line = assert_clear_error(code, err)
    if physical_memory() is None:
        assert "episodes must be at most 9223372036854775807" in line
    else:
        n = len(CONDITIONS)
        assert f"500 runs x 100000000000000000000 episodes x {n} conditions would need about" \
               in line and "this machine's memory of" in line


def test_memory_estimate_counts_what_the_runs_hold():
    cfg = ProtocolConfig(case="gridworld", runs=10, episodes=100, conditions=("none",),
                         source_episodes=50, greedy_episodes=7)
    parts = memory_needed(cfg)
    assert [p[2] for p in parts] == [10 * (1024 + 2048 + 100 * 66), 50 * 66, 7 * 17]
    with_boot = memory_needed(cfg, resamples=1000)
    assert with_boot[-1][2] == 10 * (1000 * 16 + 10 * 25)  # bootstrap, jackknife n x n


@pytest.mark.parametrize("flag", ["--max-steps", "--short-advice", "--signature-level",
                                  "--model-level"])
def test_integers_beyond_64_bits_are_refused(flag, tmp_path):
    code, _, err = run("reproduce", "gridworld", flag, str(2**63), "--out", str(tmp_path / "o"))
    line = assert_clear_error(code, err)
    assert f"must be at most {INT64_MAX}" in line and "64-bit" in line
    assert flag[2:].replace("-", "_") in line
    code, _, err = run("reproduce", "gridworld", flag, str(INT64_MAX), "--dry-run",
                       "--out", str(tmp_path / "o"))
    assert code == 0, err


def test_jobs_and_resamples_limits(tmp_path):
    import os

    limit = JOBS_PER_CORE * (os.cpu_count() or 1)
    code, _, err = run("compare", "gridworld", "--jobs", str(limit + 1), "--dry-run",
                       "--out", str(tmp_path / "o"))
    assert f"--jobs must be at most {limit}" in assert_clear_error(code, err)
    assert run("compare", "gridworld", "--jobs", str(limit), "--dry-run",
               "--out", str(tmp_path / "o"))[0] == 0
    code, _, err = run("compare", "gridworld", "--resamples", "0", "--out", str(tmp_path / "o"))
    assert "--resamples must be at least 1" in assert_clear_error(code, err)
    if physical_memory() is not None:
        code, _, err = run("compare", "gridworld", "--resamples", str(10**20),
                           "--out", str(tmp_path / "o"))
        assert "lower --resamples" in assert_clear_error(code, err)


def test_from_config_goes_through_the_same_limits(tmp_path):
    import json

    cfg = ProtocolConfig(case="gridworld", runs=2, episodes=5).to_dict()
    path = tmp_path / "config.json"
    for change, words in (({"episodes": 10**20}, "per-run arrays" if physical_memory()
                           else "episodes must be at most"),
                          ({"learner": {**cfg["learner"], "max_steps": 2**63}},
                           "max_steps must be at most"),
                          ({"transfer_tau": -1.0}, "transfer tau must be positive"),
                          ({"source_seed": -3}, "source_seed must be a non-negative integer")):
        path.write_text(json.dumps({"format": "fconcepts.reproduce", "version": 1,
                                    "protocol": {**cfg, **change}}))
        code, _, err = run("reproduce", "--from", str(path), "--out", str(tmp_path / "o"))
        assert words in assert_clear_error(code, err)
        assert not (tmp_path / "o").exists()


def test_accepted_extremes_run(tmp_path):
    """Values the checks accept run for real (tiny sizes), to the end."""
    tiny = ["--runs", "1", "--episodes", "2", "--source-episodes", "5", "--greedy-episodes",
            "2", "--jobs", "1", "--no-figures", "--resamples", "20"]
    top = str(10**9 - 1)  # the largest development seed (SPEC 10)
    for extra in (["--seed", top], ["--source-seed", top], ["--target-id-seed", top],
                  ["--order", "shuffle", "--order-seed", top], ["--evaluation", str(10**8 - 1)],
                  ["--tau-scale", "1e308"], ["--tau-decay", "1e308"], ["--tau-min", "1e-300"],
                  ["--K", "1e308"], ["--transfer-tau", "1e-300"], ["--thresholds", "1e-300,1e308"],
                  ["--conditions", "localisation-short", "--short-advice", str(INT64_MAX)]):
        code, _, err = run("compare", "gridworld", *tiny, *extra,
                           "--out", str(tmp_path / "_".join(extra)[:60]))
        assert code == 0, (extra, err)


# ---- input files that exist but are not array files ---------------------------------------------

def _truncated(path):
    np.savez(path, q=np.eye(3), u=np.zeros((3, 3)))
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


BAD_FILES = [
    ("/dev/null", None, ["/dev/null: exists but is not a regular file", "expected a points file"]),
    ("empty.npz", lambda p: p.write_bytes(b""), ["exists but is empty", "expected a points file"]),
    ("text.npz", lambda p: p.write_text("q,u\n1,2\n"),
     ["exists but is not a readable .npz archive", "a text file?"]),
    ("text.txt", lambda p: p.write_text("hello"), ["exists but is not a readable .npz archive"]),
    ("cut.npz", _truncated, ["exists but is not a readable .npz archive", "truncated or corrupt"]),
    ("one.npy", lambda p: np.save(p, np.eye(3)), ["a single .npy array, not an .npz archive"]),
    ("folder.npz", lambda p: p.mkdir(), ["is a folder; expected a points file"]),
    ("empty.json", lambda p: p.write_bytes(b""), ["exists but is empty", "JSON points file"]),
    ("nope.npz", None, ["nope.npz: no such file"]),
]


@pytest.mark.parametrize("flag", ["--points", "--q-table"])
@pytest.mark.parametrize("name, make, words", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_files_that_are_not_array_files(tmp_path, flag, name, make, words):
    path = tmp_path / name if not name.startswith("/") else name
    if make is not None:
        make(path)
    if flag == "--q-table":  # a Q-table is an .npz only
        words = [w.replace("a points file", "a Q-table").replace("JSON points file",
                                                                 "expected a Q-table")
                 for w in words]
    code, _, err = run("concepts", "build", flag, str(path), "--thresholds", "0.5",
                       "--out", str(tmp_path / "h.json"))
    line = assert_clear_error(code, err)
    for w in words:
        assert w in line, (w, line)
    assert not (tmp_path / "h.json").exists()


def test_an_npz_is_still_read(tmp_path):
    np.savez(tmp_path / "p.npz", q=np.eye(3), u=np.zeros((3, 3)))
    assert zipfile.is_zipfile(tmp_path / "p.npz")
    code, out, err = run("concepts", "build", "--points", str(tmp_path / "p.npz"),
                         "--thresholds", "0.5", "--out", str(tmp_path / "h.json"))
    assert code == 0, err
    assert "3 points -> 1 levels" in out


def test_running_out_of_memory_is_one_line(tmp_path, monkeypatch):
    """What the size checks cannot foresee: a MemoryError is an exit-2 line, no traceback."""
    import fconcepts.reproduce

    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(fconcepts.reproduce, "run_case", exhausted)
    code, _, err = run("reproduce", "gridworld", "--runs", "1", "--out", str(tmp_path / "o"))
    assert "out of memory" in assert_clear_error(code, err)
