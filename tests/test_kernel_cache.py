"""Numba's cache keyed on every kernel's source (fconcepts._kernels): an edit of a callee
module reaches the functions that inline it, in a new process, although their own files are
unchanged (numba alone would load them from the cache as they were)."""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numba
import pytest

import fconcepts
from fconcepts import _kernels
from fconcepts._kernels import kernel_cache_dir, kernel_sources_digest, prune_cache_dirs

PACKAGE = Path(fconcepts.__file__).resolve().parent
KERNELS = PACKAGE / "_kernels"

# sparse_filter._reward_class compares with identification.REWARD_TOL, a global numba freezes
# into the compiled function: the callee-module edit of the test
PROBE = ("import numpy as np, numba\n"
         "from fconcepts._kernels.sparse_filter import _reward_class\n"
         "print(_reward_class(np.array([0.0]), 0.5), sum(_reward_class.stats.cache_hits.values()),"
         " repr(numba.config.CACHE_DIR))\n")


@pytest.fixture
def package_copy(tmp_path):
    dst = tmp_path / "src" / "fconcepts"
    shutil.copytree(PACKAGE, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _probe(src, cache):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env["PYTHONPATH"] = str(src)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, check=True, cwd=src)
    cls, hits, cache_dir = out.stdout.split()
    return int(cls), int(hits), cache_dir


@pytest.mark.parametrize("user_dir", [True, False], ids=["NUMBA_CACHE_DIR", "in-tree"])
def test_an_edit_of_a_callee_module_reaches_its_callers_cache(package_copy, tmp_path,
                                                              user_dir):
    cache = tmp_path / "cache" if user_dir else None
    src = package_copy.parent
    assert _probe(src, cache) == (-1, 0, repr(str(cache or "")))  # compiled, numba's own kept
    assert _probe(src, cache)[:2] == (-1, 1)  # then loaded from the cache
    ident = package_copy / "_kernels" / "identification.py"
    text = ident.read_text()
    assert "REWARD_TOL = " in text
    ident.write_text(text.replace("REWARD_TOL = ", "REWARD_TOL = 1.0 + 0 * ", 1))
    assert _probe(src, cache)[:2] == (0, 0)  # the new tolerance: compiled again
    base = cache if user_dir else package_copy / "_kernels" / "__pycache__"
    assert sorted(p.name for p in base.glob("numba-*")) == sorted(
        [f"numba-{kernel_sources_digest(KERNELS)}",
         f"numba-{kernel_sources_digest(package_copy / '_kernels')}"])
    ident.write_text(text)  # back: the first directory again, its cache still good
    assert _probe(src, cache)[:2] == (-1, 1)


def test_the_digest_reads_contents_and_names_not_time_stamps(tmp_path):
    for name in ("a.py", "b.py"):
        (tmp_path / name).write_text(f"x = '{name}'\n")
    d = kernel_sources_digest(tmp_path)
    os.utime(tmp_path / "a.py", (0, 0))
    assert kernel_sources_digest(tmp_path) == d
    (tmp_path / "a.py").write_text("x = 'a.py' \n")
    assert kernel_sources_digest(tmp_path) != d
    (tmp_path / "a.py").write_text("x = 'a.py'\n")
    assert kernel_sources_digest(tmp_path) == d
    (tmp_path / "a.py").rename(tmp_path / "c.py")
    assert kernel_sources_digest(tmp_path) != d
    (tmp_path / "notes.txt").write_text("not a source")
    (tmp_path / "c.py").rename(tmp_path / "a.py")
    assert kernel_sources_digest(tmp_path) == d


def test_the_cache_dir_and_numbas_own_setting(tmp_path):
    digest = kernel_sources_digest(KERNELS)
    assert kernel_cache_dir(KERNELS, str(tmp_path)) == tmp_path / f"numba-{digest}"
    assert kernel_cache_dir(KERNELS).parent == KERNELS / "__pycache__"
    assert numba.config.CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR", "")  # restored
    # every kernel module is imported under the setting, a new one too
    assert [p.stem for p in KERNELS.glob("*.py") if p.stem != "__init__"
            and f"fconcepts._kernels.{p.stem}" not in sys.modules] == []


def test_a_package_folder_that_is_not_writable_caches_in_the_users_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(_kernels, "_writable", lambda folder: False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert kernel_cache_dir(KERNELS) == (tmp_path / "fconcepts"
                                         / f"numba-{kernel_sources_digest(KERNELS)}")


def test_pruning_keeps_the_current_and_the_most_recent_others(tmp_path):
    now = time.time()
    dirs = []
    for k in range(5):
        p = tmp_path / f"numba-{k}"
        p.mkdir()
        (p / "f.nbi").write_text("x")
        os.utime(p, (now - 100 * k, now - 100 * k))  # numba-0 the most recent
        dirs.append(p)
    (tmp_path / "other").mkdir()
    gone = prune_cache_dirs(dirs[4], keep=2)  # the oldest is the current one
    assert sorted(gone) == [dirs[2], dirs[3]]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["numba-0", "numba-1", "numba-4",
                                                          "other"]
    assert prune_cache_dirs(dirs[4], keep=2) == []
