"""The Ray backend (issue 16), on one real local Ray instance for the whole test session
(loopback only, 2 CPUs, no dashboard, usage statistics off): a sweep's ``metrics.csv`` equals
the processes backend's byte for byte; a Ray worker killed by SIGKILL mid-sweep and the
driver interrupted by Ctrl-C and rerun both complete with nothing finished recomputed and the
uninterrupted results; ``compare --backend ray`` writes the files of ``compare``."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from fconcepts import sweep as sw
from fconcepts import sweep_run as swr
from fconcepts.cli import main

os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # a local node on 127.0.0.1 only
ray = pytest.importorskip("ray")

SWEEP = """
case = "gridworld"
conditions = ["none", "hierarchy"]
runs = 12
episodes = 30
source_episodes = 300
greedy_episodes = 5
source_seed = [1, 2]
transfer_tau = [1.0, 0.1]
[sweep]
resamples = 50
block_runs = 2
figures = false
"""


@pytest.fixture(scope="session")
def ray_cluster():
    """One local Ray instance for the session; its address, for drivers in subprocesses."""
    from fconcepts.backends import start_ray

    started = start_ray(None, 2)
    yield ray.get_runtime_context().gcs_address
    if started:
        ray.shutdown()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sweep on the processes backend (2 workers): the results to equal."""
    tmp = tmp_path_factory.mktemp("sweep-ray")
    path = tmp / "sweep.toml"
    path.write_text(SWEEP)
    swr.run_sweep(sw.load_sweep(path), tmp / "processes", jobs=2)
    return path, tmp / "processes"


def _cells(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in (folder / "cells").glob("*.npz")}


def test_the_local_instance_is_loopback_only(ray_cluster):
    assert ray_cluster.startswith("127.0.0.1:")
    assert all(n["NodeManagerAddress"] == "127.0.0.1" for n in ray.nodes())
    code = ("import os; from fconcepts.backends import make_backend; make_backend('ray', 1); "
            "import ray, ray._private.services as s; print(s.get_node_ip_address(), "
            "os.environ['RAY_USAGE_STATS_ENABLED'])")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.stdout.split() == ["127.0.0.1", "0"], proc.stderr  # as the CLI starts it


def test_ray_gives_the_bytes_of_the_processes_backend(ray_cluster, reference, tmp_path):
    path, ref = reference
    res = swr.run_sweep(sw.load_sweep(path), tmp_path / "ray", backend="ray")
    assert res.computed_cells == len(res.cells) == 2 * 2 * 6 * 2
    assert res.computed_sources == 2  # once per distinct source, shared by both temperatures
    assert (tmp_path / "ray" / "metrics.csv").read_bytes() == (ref / "metrics.csv").read_bytes()
    assert sorted(_cells(tmp_path / "ray")) == sorted(_cells(ref))


def _executing_workers() -> list[int]:
    """Pids of the Ray workers executing a task now (their title ``ray::_ray_call``)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if (d / "cmdline").read_bytes().startswith(b"ray::_ray_call"):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


def test_a_worker_killed_mid_sweep_is_retried_and_nothing_finished_is_recomputed(
        ray_cluster, reference, tmp_path):
    path, ref = reference
    out = tmp_path / "killed"
    killed: list[int] = []

    def kill_one() -> None:  # once a cell is stored, SIGKILL a worker running another
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            if (out / "cells").is_dir() and any((out / "cells").glob("*.npz")):
                for pid in _executing_workers():
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    break
            time.sleep(0.005)

    watcher = threading.Thread(target=kill_one)
    watcher.start()
    res = swr.run_sweep(sw.load_sweep(path), out, backend="ray")
    watcher.join()
    assert killed, "no worker was caught running a task"
    assert res.computed_cells == len(res.cells)
    assert (out / "metrics.csv").read_bytes() == (ref / "metrics.csv").read_bytes()
    again = swr.run_sweep(sw.load_sweep(path), out, backend="ray", reduce=False)
    assert again.computed_cells == 0 and again.computed_sources == 0


@pytest.mark.parametrize("backend", ["ray", "processes"])
def test_ctrl_c_then_rerun_completes_without_recomputing(ray_cluster, reference, tmp_path,
                                                        backend):
    path, ref = reference
    out = tmp_path / backend
    cmd = [sys.executable, "-m", "fconcepts", "sweep", str(path), "--out", str(out),
           "--backend", backend, "--jobs", "2"]
    if backend == "ray":
        cmd += ["--address", ray_cluster]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and \
            len(list((out / "cells").glob("*.npz")) if (out / "cells").is_dir() else []) < 3:
        time.sleep(0.01)
    assert proc.poll() is None, "the sweep finished before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    before = _cells(out)
    assert 3 <= len(before) < 48
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"{48 - len(before)} computed, {len(before)} found" in proc.stdout
    after = _cells(out)
    assert all(after[name] == t for name, t in before.items())  # nothing finished redone
    assert (out / "metrics.csv").read_bytes() == (ref / "metrics.csv").read_bytes()


def test_compare_on_ray_writes_the_files_of_compare(ray_cluster, tmp_path):
    args = ["compare", "taxi", "--runs", "4", "--episodes", "20", "--source-episodes", "200",
            "--conditions", "none,hierarchy", "--resamples", "30", "--no-figures"]
    assert main([*args, "--out", str(tmp_path / "p"), "--jobs", "2"]) == 0
    assert main([*args, "--out", str(tmp_path / "r"), "--backend", "ray"]) == 0
    for name in ("metrics.csv", "compare.md", "curves.csv"):
        assert (tmp_path / "r" / "taxi" / name).read_bytes() == \
            (tmp_path / "p" / "taxi" / name).read_bytes(), name
    a, b = (np.load(tmp_path / x / "taxi" / "results.npz") for x in ("p", "r"))
    assert all(np.array_equal(a[k], b[k]) for k in a.files if k != "config_json")
