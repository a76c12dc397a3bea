"""Reliability, interruption (issue 5): a real ``fconcepts reproduce`` (or ``compare``)
subprocess is stopped mid-run by Ctrl-C (SIGINT), SIGTERM or kill -9, serial and with 2 worker
processes; the same command then resumes. Finished runs are kept and not recomputed, the final
results equal an uninterrupted run's, no half-written file looks like a finished run, the exit
is clean (no traceback) and no worker process outlives the command.

``test_reproduce.py`` already covers SIGKILL and SIGTERM of a serial run; this adds SIGINT, the
parallel variants, ``compare``, the exit codes and messages, and the workers' fate.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fconcepts.cli import main

ARGS = ["taxi", "--episodes", "40", "--source-episodes", "300", "--no-figures"]
RUNS = 40
# compare with the paper's two conditions computes the very runs reproduce does
EXTRA = {"reproduce": [], "compare": ["--conditions", "none,hierarchy", "--resamples", "20"]}


def cli(command: str, *args: str) -> list[str]:
    return [sys.executable, "-m", "fconcepts", command, *args]


def results(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "results.npz") as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole")
    assert main(["reproduce", *ARGS, "--runs", str(RUNS), "--jobs", "1", "--out", str(out)]) == 0
    return results(out / "taxi")


def children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def gone(pid: int, timeout: float = 10.0) -> bool:
    """Whether process ``pid`` ended (a zombie awaiting its reaper counts as ended)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.05)
    return False


def interrupt(out: Path, jobs: int, how: str, command: str = "reproduce"
              ) -> tuple[subprocess.CompletedProcess, list[int]]:
    """Start the command, stop it once 3 runs are saved; return its outcome and its workers."""
    proc = subprocess.Popen(cli(command, *ARGS, *EXTRA[command], "--runs", str(RUNS),
                                "--jobs", str(jobs), "--out", str(out)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    runs = out / "taxi" / "runs"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and len(list(runs.glob("run_*.npz"))) < 3:
        time.sleep(0.01)
    workers = children(proc.pid)
    if how == "ctrl-c":  # a terminal's Ctrl-C reaches the whole foreground process group
        os.killpg(proc.pid, signal.SIGINT)
    else:
        os.kill(proc.pid, {"sigterm": signal.SIGTERM, "sigkill": signal.SIGKILL}[how])
    try:
        _, err = proc.communicate(timeout=60)  # hangs if a worker kept the pipe open
    finally:
        for pid in [proc.pid, *workers]:  # never leave a stray process behind a failed test
            if not gone(pid, 0.1):
                os.kill(pid, signal.SIGKILL)
    return subprocess.CompletedProcess(proc.args, proc.returncode, "", err), workers


@pytest.mark.parametrize("how, jobs, code, message, command", [
    ("ctrl-c", 1, 130, "fconcepts: interrupted", "reproduce"),
    ("sigterm", 1, 143, "fconcepts: terminated (SIGTERM)", "reproduce"),
    ("ctrl-c", 2, 130, "fconcepts: interrupted", "reproduce"),
    ("sigterm", 2, 143, "fconcepts: terminated (SIGTERM)", "reproduce"),
    ("sigkill", 2, -signal.SIGKILL, None, "reproduce"),
    ("sigkill", 2, -signal.SIGKILL, None, "compare"),
])
def test_interrupted_run_resumes_to_identical_results(uninterrupted, tmp_path, how, jobs, code,
                                                      message, command):
    done, workers = interrupt(tmp_path, jobs, how, command)
    assert done.returncode == code, done.stderr
    assert "Traceback" not in done.stderr
    if message:
        assert message in done.stderr and "the same command resumes" in done.stderr
    if jobs > 1:
        assert len(workers) >= jobs
        assert all(gone(pid) for pid in workers), "a worker outlived the command"
    runs = tmp_path / "taxi" / "runs"
    finished = sorted(runs.glob("run_*.npz"))
    assert 3 <= len(finished) < RUNS, "the run should be stopped mid-way"
    # every file that looks like a finished run is one: complete, with every array
    keys = None
    for p in finished:
        with np.load(p) as z:
            keys = keys or set(z.files)
            assert set(z.files) == keys and all(z[k].size > 0 for k in z.files), p
    others = [p.name for p in runs.iterdir() if not p.name.startswith("run_")]
    assert all(name.startswith(".") and name.endswith(".tmp") for name in others), others
    mtimes = {p.name: p.stat().st_mtime_ns for p in finished}
    assert not (tmp_path / "taxi" / "results.npz").exists()

    # the same command resumes: finished runs kept as they are, the others computed
    assert main([command, *ARGS, *EXTRA[command], "--runs", str(RUNS), "--jobs", str(jobs),
                 "--out", str(tmp_path)]) == 0
    for name, t in mtimes.items():
        assert (runs / name).stat().st_mtime_ns == t, f"{name} was recomputed"
    assert len(list(runs.glob("run_*.npz"))) == RUNS
    assert not [p for p in runs.iterdir() if p.name.endswith(".tmp")]  # leftovers tidied
    got = results(tmp_path / "taxi")
    assert got.keys() == uninterrupted.keys()
    for k in got:
        np.testing.assert_array_equal(got[k], uninterrupted[k], err_msg=k)
