"""``fconcepts bench`` runs from a regular installation (a wheel), not only from a checkout:
the benchmarks ship inside the package."""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_runs_from_an_installed_wheel(tmp_path):
    project = tmp_path / "project"  # a copy, so that the build leaves nothing in the checkout
    shutil.copytree(ROOT / "src", project / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, project / name)
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                            str(tmp_path / "wheel"), str(project)], capture_output=True,
                           text=True)
    assert built.returncode == 0, built.stderr
    wheel = next((tmp_path / "wheel").glob("*.whl"))
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        z.extractall(site)
    assert "fconcepts/bench/bench_hierarchy.py" in names
    assert "fconcepts/bench/bench_learning.py" in names
    env = {**os.environ, "PYTHONPATH": str(site)}
    env.pop("FCONCEPTS_BENCHMARKS", None)
    code = ("import fconcepts, sys; print(fconcepts.__file__); from fconcepts.cli import main; "
            "sys.exit(main(['bench', '--only', 'hierarchy', '--quick', '--json']))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert Path(lines[0]).is_relative_to(site)  # the installed copy ran, not the checkout
    records = [json.loads(x) for x in lines[1:]]
    names = {r["name"] for r in records}
    assert "hierarchy.build_time.n1000" in names and all(r["value"] > 0 for r in records)
