"""Stale results are refused (issue 12): a folder is resumed only when its runs were produced
by the same code, versions and input-file contents (:mod:`fconcepts.provenance`), and every
run file says so itself. A comment or docstring changes nothing; any code change does."""

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fconcepts import provenance
from fconcepts.cli import main
from fconcepts.experiments import ProtocolConfig

TINY = ["--runs", "2", "--episodes", "5", "--source-episodes", "300", "--jobs", "1",
        "--no-figures"]
PACKAGE = Path(provenance.__file__).parent
MAPS = PACKAGE / "worlds" / "maps"


def reproduce(capsys, *args: str) -> tuple[int, list[str]]:
    """``fconcepts reproduce ARGS`` in this process: the exit code and stderr's lines."""
    capsys.readouterr()
    code = main(["reproduce", *args])
    return code, capsys.readouterr().err.strip().splitlines()


def results(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "results.npz") as z:
        return {k: z[k] for k in z.files if k != "config_json"}


def assert_same_results(a: Path, b: Path) -> None:
    x, y = results(a), results(b)
    assert x.keys() == y.keys()
    for k in x:
        np.testing.assert_array_equal(x[k], y[k], err_msg=k)


def snapshot(folder: Path) -> dict[Path, bytes]:
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def assert_refused(code: int, err: list[str], *words: str) -> None:
    """Exit 2 with one line naming what differs and how to go on."""
    assert code == 2 and len(err) == 1, err
    for w in ("fconcepts: error:", "--overwrite", "another --out", *words):
        assert w in err[0], (w, err[0])


# ---- the normalised code: on strings ------------------------------------------------------

SOURCE = '''"""A module."""

import numpy as np


def step(q, alpha=0.1):
    """One update (eq. 1)."""
    # the learning rate scales the error
    return (1 - alpha) * q + alpha * np.max(q)


class Learner:
    """A learner."""

    gamma = 0.9
'''


@pytest.mark.parametrize("edit", [
    lambda s: s.replace("# the learning rate scales the error", "# another comment"),
    lambda s: s.replace('"""One update (eq. 1)."""', '"""Another docstring, longer."""'),
    lambda s: s.replace('    """One update (eq. 1)."""\n', ""),
    lambda s: s.replace('"""A module."""', '"""Another module docstring."""'),
    lambda s: s.replace('    """A learner."""\n', '    """A learner\n\n    of values."""\n'),
    lambda s: s + "\n\n# a trailing comment\n",
    lambda s: s.replace("(1 - alpha) * q + alpha * np.max(q)",
                        "((1 - alpha) * q\n            + alpha * np.max(q))  # reformatted"),
], ids=["comment", "docstring", "docstring-removed", "module-docstring", "class-docstring",
        "trailing-comment", "formatting"])
def test_comments_docstrings_and_formatting_leave_the_digest(edit):
    changed = edit(SOURCE)
    assert changed != SOURCE
    assert provenance.source_digest(changed) == provenance.source_digest(SOURCE)


@pytest.mark.parametrize("edit", [
    lambda s: s.replace("alpha=0.1", "alpha=0.2"),
    lambda s: s.replace("(1 - alpha) * q", "(1 + alpha) * q"),
    lambda s: s.replace("np.max(q)", "np.min(q)"),
    lambda s: s.replace("gamma = 0.9", "gamma = 0.9\n    K = 1.0"),
    lambda s: s.replace("def step(q, alpha=0.1)", "def step(q, alpha=0.1, beta=0)"),
    lambda s: s.replace("import numpy as np", "import numpy as np\nimport math"),
    lambda s: s.replace("# the learning rate scales the error", "q = q.copy()"),
    lambda s: s.replace('"""One update (eq. 1)."""', '"""One update."""\n    "a string"'),
], ids=["default", "operator", "call", "attribute", "parameter", "import", "statement",
        "expression-after-docstring"])
def test_any_code_change_moves_the_digest(edit):
    changed = edit(SOURCE)
    assert provenance.source_digest(changed) != provenance.source_digest(SOURCE)


def test_bad_source_is_a_clear_error():
    with pytest.raises(ValueError, match="broken.py: not valid Python"):
        provenance.source_digest("def f(:\n", "broken.py")


# ---- the code digest of the package ---------------------------------------------------------

def _relative(files: list[Path], root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in files}


def test_the_digest_covers_the_kernels_and_what_they_depend_on_not_the_cli():
    files = _relative(provenance.code_files(), PACKAGE)
    for name in ("_kernels/learning.py", "_kernels/advice.py", "_kernels/clustering.py",
                 "learning.py", "transfer.py", "identification.py", "conditions.py",
                 "conditions_base.py", "conditions_identification.py",
                 "experiments.py", "clustering.py", "hierarchy.py", "functional.py",
                 "perception.py", "worlds/gridworld.py", "worlds/taxi.py", "cases.py",
                 "seeding.py", "runner.py", "backends.py", "reproduce.py",
                 "sweep.py", "sweep_cells.py", "sweep_run.py",
                 "worlds/maps/default.txt"):
        assert name in files, name
    for name in ("cli.py", "cli_protocol.py", "cli_reproduce.py", "__main__.py", "plots.py",
                 "report.py", "worlds/render.py", "bench/bench_learning.py", "reference.py",
                 "reference_identification.py", "reference_filter.py", "metrics.py",
                 "statistics.py", "survival.py", "transfer_metrics.py", "compare.py",
                 "sensitivity.py"):
        assert name not in files, name
    assert all("__pycache__" not in f for f in files)


def _top_level_imports(path: Path) -> set[str]:
    """The fconcepts modules ``path`` imports when it is imported (not inside functions, not
    under ``if TYPE_CHECKING``)."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return {m for m in out if m.split(".")[0] == "fconcepts"}


def test_no_counted_module_imports_a_left_out_one():
    """The rule of :data:`provenance.EXCLUDED` holds only if the code that produces results
    never needs a left-out module: none of them is imported at the top of a counted one."""
    counted = [p for p in provenance.code_files() if p.suffix == ".py"]
    left_out = {p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts} - set(counted)
    names = {".".join(("fconcepts", *p.relative_to(PACKAGE).with_suffix("").parts))
             for p in left_out}
    assert "fconcepts.cli" in names and "fconcepts.plots" in names
    for p in counted:
        bad = _top_level_imports(p) & names
        assert not bad, f"{p.relative_to(PACKAGE)} imports {bad}, which code_digest leaves out"


@pytest.fixture
def package_copy(tmp_path):
    copy = tmp_path / "fconcepts"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def digest_of(copy: Path) -> str:
    return provenance.digest_files(provenance.code_files(copy), copy)


def test_a_copy_of_the_package_has_the_digest_of_this_process(package_copy):
    assert digest_of(package_copy) == provenance.code_digest()
    assert provenance.code_digest() is provenance.code_digest()  # computed once


def test_a_comment_in_a_kernel_changes_nothing_a_code_change_does(package_copy):
    kernel = package_copy / "_kernels" / "learning.py"
    text = kernel.read_text()
    base = digest_of(package_copy)
    kernel.write_text("# a new comment at the top\n" + text.replace(
        '"""', '"""A reworded docstring. ', 1))
    assert digest_of(package_copy) == base
    kernel.write_text(text + "\n\nSOME_CONSTANT = 1\n")
    assert digest_of(package_copy) != base
    kernel.write_text(text)
    (package_copy / "cli_protocol.py").write_text((package_copy / "cli_protocol.py")
                                                  .read_text() + "\nX = 1\n")
    assert digest_of(package_copy) == base  # the command line is left out
    for reducer in ("statistics.py", "transfer_metrics.py", "compare.py"):
        (package_copy / reducer).write_text((package_copy / reducer).read_text() + "\nX = 1\n")
    assert digest_of(package_copy) == base  # so are the reductions of finished runs
    default_map = package_copy / "worlds" / "maps" / "default.txt"
    default_map.write_text(default_map.read_text().replace(".", "#", 1))
    assert digest_of(package_copy) != base  # the default map is an input of every run


def test_the_digest_is_the_same_in_another_process():
    code = "from fconcepts.provenance import code_digest; print(code_digest())"
    for seed in ("1", "2"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env={**os.environ, "PYTHONHASHSEED": seed}, check=True).stdout
        assert out.strip() == provenance.code_digest()


# ---- input files ----------------------------------------------------------------------------

def test_input_digests_are_of_contents_not_paths(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text((MAPS / "default.txt").read_text())
    b.write_text((MAPS / "default.txt").read_text())
    digest = {p: provenance.input_digests(ProtocolConfig(case="gridworld",
                                                         options={"map": str(p)}))
              for p in (a, b)}
    assert set(digest[a]) == {"map"} and digest[a] == digest[b]
    assert provenance.input_digests(ProtocolConfig(case="gridworld")) == {}  # the default map
    a.write_text((MAPS / "scattered.txt").read_text())
    cfg = ProtocolConfig(case="gridworld", options={"map": str(a)}, concepts=str(b))
    assert provenance.input_digests(cfg)["map"] != digest[b]["map"]
    assert set(provenance.input_digests(cfg)) == {"map", "concepts"}
    rec = provenance.record(cfg)
    assert rec["inputs"]["map"] == {"path": str(a), "sha256": provenance.file_digest(a)}
    with pytest.raises(ValueError, match="concept file .*missing.json: no such file"):
        provenance.input_digests(ProtocolConfig(case="gridworld",
                                                concepts=str(tmp_path / "missing.json")))


def test_differences_name_what_differs():
    cfg = ProtocolConfig(case="gridworld")
    rec = provenance.record(cfg)
    assert provenance.differences(rec, rec) == []
    other = json.loads(json.dumps(rec))
    other["versions"]["numpy"] = "1.0.0"
    other["code"] = "ab" * 32
    other["inputs"] = {"map": {"path": "m.txt", "sha256": "cd" * 32}}
    diffs = provenance.differences(other, rec)
    assert diffs == [f"another numpy (stored 1.0.0, now {rec['versions']['numpy']})",
                     f"other code (code digest: stored {'ab' * 6}, now {rec['code'][:12]})",
                     f"other contents of the map file m.txt (sha256: stored {'cd' * 6}, "
                     "now none)"]
    assert provenance.phrase(["a", "b", "c"]) == "a, b and c"


# ---- end to end: resuming refuses stale results ---------------------------------------------

def test_an_unchanged_resume_reuses_every_run(capsys, tmp_path):
    assert reproduce(capsys, "gridworld", *TINY, "--out", str(tmp_path))[0] == 0
    folder = tmp_path / "gridworld"
    doc = json.loads((folder / "config.json").read_text())
    assert doc["layout"] == 2 and doc["provenance"] == provenance.record(
        ProtocolConfig.from_dict(doc["protocol"]))
    for p in (folder / "runs").glob("run_*.npz"):  # every run file says what produced it
        with np.load(p) as z:
            assert json.loads(str(z["config_json"])) == {"protocol": doc["protocol"],
                                                         "provenance": doc["provenance"]}
    with np.load(folder / "results.npz") as z:
        assert json.loads(str(z["config_json"]))["provenance"] == doc["provenance"]
    first = results(folder)
    mtimes = {p: p.stat().st_mtime_ns for p in (folder / "runs").iterdir()}
    assert reproduce(capsys, "gridworld", *TINY, "--out", str(tmp_path))[0] == 0
    assert {p: p.stat().st_mtime_ns for p in (folder / "runs").iterdir()} == mtimes
    again = results(folder)
    assert all(np.array_equal(first[k], again[k]) for k in first)


def test_an_edited_map_file_is_refused(capsys, tmp_path):
    map_file = tmp_path / "map.txt"
    map_file.write_text((MAPS / "default.txt").read_text())
    args = ["gridworld", *TINY, "--map", str(map_file), "--out", str(tmp_path / "out")]
    assert reproduce(capsys, *args)[0] == 0
    folder = tmp_path / "out" / "gridworld"
    map_file.write_text((MAPS / "scattered.txt").read_text())  # same path, other content
    before = snapshot(folder)
    code, err = reproduce(capsys, *args)
    assert_refused(code, err, f"results in {folder} were produced with other contents of the "
                              f"map file {map_file} (sha256: stored ")
    assert snapshot(folder) == before  # nothing lost
    assert reproduce(capsys, *args, "--overwrite")[0] == 0  # recomputed
    fresh = tmp_path / "fresh"
    assert reproduce(capsys, "gridworld", *TINY, "--map", str(map_file), "--out",
                     str(fresh))[0] == 0
    assert_same_results(folder, fresh / "gridworld")
    assert reproduce(capsys, *args)[0] == 0  # and resumes from then on


def test_an_edited_concept_file_is_refused(capsys, tmp_path):
    concepts = tmp_path / "concepts.json"

    def build(thresholds: str) -> None:
        assert main(["concepts", "build", "--example", "5.1", "--thresholds", thresholds,
                     "--out", str(concepts)]) == 0

    build("0.3,0.5,0.7")
    args = ["gridworld", *TINY, "--concepts", str(concepts), "--out", str(tmp_path / "out")]
    assert reproduce(capsys, *args)[0] == 0
    folder = tmp_path / "out" / "gridworld"
    build("0.2,0.5,0.9")  # the same path, other concepts
    before = snapshot(folder)
    code, err = reproduce(capsys, *args)
    assert_refused(code, err, "other contents of the concept file", str(concepts))
    assert snapshot(folder) == before
    assert reproduce(capsys, *args, "--overwrite")[0] == 0
    assert reproduce(capsys, *args)[0] == 0


def test_other_code_is_refused_and_overwrite_recomputes(capsys, tmp_path, monkeypatch):
    args = ["gridworld", *TINY, "--out", str(tmp_path)]
    assert reproduce(capsys, *args)[0] == 0
    folder = tmp_path / "gridworld"
    first, before = results(folder), snapshot(folder)
    real = provenance.code_digest()
    monkeypatch.setattr(provenance, "code_digest", lambda: "0" * 64)  # as if the code changed
    code, err = reproduce(capsys, *args)
    assert_refused(code, err, f"results in {folder} were produced with other code (code digest: "
                              f"stored {real[:12]}, now 000000000000)")
    assert snapshot(folder) == before
    assert reproduce(capsys, *args, "--overwrite")[0] == 0
    assert json.loads((folder / "config.json").read_text())["provenance"]["code"] == "0" * 64
    again = results(folder)
    assert all(np.array_equal(first[k], again[k]) for k in first)  # the very same code, really
    assert reproduce(capsys, *args)[0] == 0  # the new digest resumes
    monkeypatch.undo()
    assert_refused(*reproduce(capsys, *args), "other code")  # and the real one is refused


@pytest.mark.parametrize("name, value", [("fconcepts", "9.9.9"), ("numpy", "1.0.0"),
                                         ("python", "3.99.0")])
def test_other_versions_are_refused(capsys, tmp_path, monkeypatch, name, value):
    args = ["gridworld", *TINY, "--out", str(tmp_path)]
    assert reproduce(capsys, *args)[0] == 0
    folder = tmp_path / "gridworld"
    before = snapshot(folder)
    real = provenance.versions()
    monkeypatch.setattr(provenance, "versions", lambda extra=(): {**real, name: value})
    code, err = reproduce(capsys, *args)
    assert_refused(code, err, f"were produced with another {name} (stored {real[name]}, now "
                              f"{value})")
    assert snapshot(folder) == before
    assert reproduce(capsys, *args, "--overwrite")[0] == 0


@pytest.mark.parametrize("how, words", [
    ("other-seed", "holds results of other parameters (differing: seed)"),
    ("other-code", "was produced with other code (code digest: stored 111111111111, now "),
    ("no-stamp", "carries no record of the code and input files that produced it"),
])
def test_a_stale_run_file_copied_in_is_refused(capsys, tmp_path, monkeypatch, how, words):
    args = ["gridworld", *TINY, "--seed", "3"]
    assert reproduce(capsys, *args, "--out", str(tmp_path / "mine"))[0] == 0
    folder = tmp_path / "mine" / "gridworld"
    runs = folder / "runs"
    if how == "other-seed":
        assert reproduce(capsys, "gridworld", *TINY, "--seed", "4", "--out",
                         str(tmp_path / "other"))[0] == 0
    elif how == "other-code":
        with monkeypatch.context() as m:
            m.setattr(provenance, "code_digest", lambda: "1" * 64)
            assert reproduce(capsys, *args, "--out", str(tmp_path / "other"))[0] == 0
    if how == "no-stamp":  # as an earlier version wrote it
        with np.load(runs / "run_00001.npz") as z:
            arrays = {k: z[k] for k in z.files if k != "config_json"}
        np.savez(runs / "run_00001.npz", **arrays)
    else:
        shutil.copy(tmp_path / "other" / "gridworld" / "runs" / "run_00001.npz", runs)
    before = snapshot(folder)
    code, err = reproduce(capsys, *args, "--out", str(tmp_path / "mine"))
    assert_refused(code, err, f"run file {runs / 'run_00001.npz'} {words}")
    assert snapshot(folder) == before
    kept = (runs / "run_00000.npz").stat().st_mtime_ns
    assert reproduce(capsys, *args, "--out", str(tmp_path / "mine"), "--overwrite")[0] == 0
    assert (runs / "run_00000.npz").stat().st_mtime_ns == kept  # the good run is kept
    assert reproduce(capsys, *args, "--out", str(tmp_path / "fresh"))[0] == 0
    assert_same_results(folder, tmp_path / "fresh" / "gridworld")  # the stale one recomputed


def test_a_config_without_provenance_is_refused(capsys, tmp_path):
    args = ["gridworld", *TINY, "--out", str(tmp_path)]
    assert reproduce(capsys, *args)[0] == 0
    path = tmp_path / "gridworld" / "config.json"
    doc = json.loads(path.read_text())
    del doc["provenance"]
    path.write_text(json.dumps(doc))
    assert_refused(*reproduce(capsys, *args), f"{path} records no provenance")
    assert reproduce(capsys, *args, "--overwrite")[0] == 0
