"""``fconcepts sweep`` on the processes backend (issue 16): the sweep file's checks (each bad
file exits 2 with one line naming the key, before any work), the grid's expansion, keys by
content, byte-identical outputs for any number of workers, resuming and ``--overwrite``,
sources trained once per distinct source, a sweep setting equal to ``reproduce``, and the
shipped maps by name."""

import itertools
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts import sweep as sw
from fconcepts import sweep_cells as swc
from fconcepts import sweep_run as swr
from fconcepts.cli import main
from fconcepts.errors import InputError

# a small sweep: 2 maps x 2 transfer temperatures of the grid world, 2 noises of the taxi;
# one source per map (gridworld) and per noise (taxi), shared by both temperatures
SMALL = """
case = ["gridworld", "taxi"]
conditions = ["none", "hierarchy"]
runs = 4
episodes = 20
source_episodes = 200
greedy_episodes = 5
transfer_tau = [1.0, 0.1]
[gridworld]
map = ["default", "scattered"]
[taxi]
noise = [0.1, 0.2]
transfer_tau = 1.0
[sweep]
resamples = 50
block_runs = 2
figures = false
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small sweep run with 2 processes (with figures), and its file."""
    tmp = tmp_path_factory.mktemp("small")
    path = write(tmp, SMALL)
    assert main(["sweep", str(path), "--out", str(tmp / "out"), "--jobs", "2"]) == 0
    return path, tmp / "out"


# ---- the file: checks and expansion ---------------------------------------------------------

BAD = {
    "unknown key": ("case = 'taxi'\nrunz = 3\n", "runz"),
    "wrong type": ("case = 'taxi'\nruns = 'many'\n", "runs must be an integer"),
    "wrong type in a list": ("case = 'taxi'\nalpha = [0.1, 'x']\n", "alpha must be a number"),
    "empty list": ("case = 'taxi'\nseed = []\n", "seed is an empty list"),
    "empty thresholds": ("case = 'taxi'\nthresholds = []\n", "thresholds is an empty list"),
    "unknown case": ("case = ['taxi', 'chess']\n", "case 'chess' is unknown"),
    "unknown condition": ("case = 'taxi'\nconditions = ['none', 'magic']\n",
                          "unknown condition 'magic'"),
    "a key some case lacks": ("case = ['gridworld', 'taxi']\nmap = 'scattered'\n",
                              "top-level key map is an option case 'taxi' lacks"),
    "a table of no case": ("case = 'taxi'\n[gridworld]\nnoise = 0.1\n", "table [gridworld]"),
    "a bad choice": ("case = 'taxi'\norder = 'random'\n", "order must be one of"),
    "a bad sweep setting": ("case = 'taxi'\n[sweep]\nworkers = 3\n", "[sweep] unknown key "
                                                                    "workers"),
    "no case": ("runs = 3\n", "no key case"),
    "conditions in a table": ("case = 'taxi'\n[taxi]\nconditions = ['none']\n",
                              "[taxi] conditions: set conditions once"),
    "not TOML": ("case = [\n", "not valid TOML"),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_a_bad_sweep_file_exits_2_with_one_line_naming_the_key(tmp_path, kind, capsys):
    text, named = BAD[kind]
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, text)), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fconcepts: error: ") and "\n" not in err and named in err, err
    assert not out.exists()  # before any work


def test_the_grid_expands_every_combination_per_case_and_fixes_lists_of_numbers():
    s = sw.parse_sweep(SMALL)
    assert len(s.settings) == 2 * 2 + 2
    assert s.swept_keys == ("case", "transfer_tau", "map", "noise")
    grid = [x.swept for x in s.settings if x.case == "gridworld"]
    assert grid == [{"case": "gridworld", "transfer_tau": t, "map": m}
                    for t, m in itertools.product((1.0, 0.1), ("default", "scattered"))]
    taxi = [x for x in s.settings if x.case == "taxi"]
    assert [x.config.transfer_tau for x in taxi] == [1.0, 1.0]  # the case's table wins
    fixed = sw.parse_sweep("case = 'taxi'\nthresholds = [0.1, 0.5, 0.9]\n")
    assert len(fixed.settings) == 1 and fixed.settings[0].config.thresholds == (0.1, 0.5, 0.9)
    swept = sw.parse_sweep("case = 'taxi'\nthresholds = [[0.1, 0.9], [0.2, 0.5, 0.9]]\n")
    assert [x.config.thresholds for x in swept.settings] == [(0.1, 0.9), (0.2, 0.5, 0.9)]
    assert swept.swept_keys == ("case", "thresholds")


_KEYS = {"seed": st.integers(0, 9), "alpha": st.floats(0.01, 0.9), "runs": st.integers(1, 9),
         "order": st.sampled_from(["given", "shuffle"]), "noise": st.floats(0.0, 0.5)}


@settings(max_examples=25, deadline=None)
@given(st.data())
def test_the_number_of_settings_is_the_product_of_the_list_lengths(data):
    keys = data.draw(st.lists(st.sampled_from(sorted(_KEYS)), min_size=1, unique=True))
    lists = {k: data.draw(st.lists(_KEYS[k], min_size=1, max_size=3, unique=True))
             for k in keys}
    text = "case = 'taxi'\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in lists.items())
    s = sw.parse_sweep(text)
    assert len(s.settings) == int(np.prod([len(v) for v in lists.values()]))
    assert {tuple(x.swept[k] for k in keys) for x in s.settings} == \
        set(itertools.product(*lists.values()))


@settings(max_examples=20, deadline=None)
@given(st.permutations(["alpha = 0.2", "seed = 3", "runs = 5", "episodes = 7",
                        "transfer_tau = 0.5", "noise = 0.1"]))
def test_a_cell_key_does_not_depend_on_the_order_of_the_keys(lines):
    s = sw.parse_sweep("case = 'taxi'\n" + "\n".join(lines))
    cfg = s.settings[0].config
    assert swc.cell_key(cfg, "none", (0, 1)) == REFERENCE_KEY
    assert swc.source_key(cfg) == REFERENCE_SOURCE


_REF = sw.parse_sweep("case = 'taxi'\nalpha = 0.2\nseed = 3\nruns = 5\nepisodes = 7\n"
                      "transfer_tau = 0.5\nnoise = 0.1\n").settings[0].config
REFERENCE_KEY = swc.cell_key(_REF, "none", (0, 1))
REFERENCE_SOURCE = swc.source_key(_REF)


def test_keys_follow_the_content_not_the_run_count_nor_the_path_of_a_map(tmp_path):
    base = _REF
    assert swc.cell_key(base.with_(runs=50), "none", (0, 1)) == REFERENCE_KEY
    assert swc.cell_key(base.with_(conditions=("none",)), "none", (0, 1)) == REFERENCE_KEY
    for changed in (base.with_(episodes=8), base.with_(transfer_tau=0.4),
                    base.with_(seed=4)):
        assert swc.cell_key(changed, "none", (0, 1)) != REFERENCE_KEY
    assert swc.cell_key(base, "hierarchy", (0, 1)) != REFERENCE_KEY
    assert swc.cell_key(base, "none", (1, 2)) != REFERENCE_KEY
    # the source: not the target's parameters, but its own seed
    assert swc.source_key(base.with_(transfer_tau=0.1, episodes=3)) == REFERENCE_SOURCE
    assert swc.source_key(base.with_(source_seed=5)) != REFERENCE_SOURCE
    # a map by its contents: a copy elsewhere is the same map; an edited one another
    from fconcepts.worlds.gridmap import map_file

    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    shutil.copy(map_file("scattered"), a)
    shutil.copy(map_file("scattered"), b)
    grid = sw.parse_sweep("case = 'gridworld'\nmap = 'scattered'\n").settings[0].config
    keys = [swc.cell_key(grid.with_(options={**grid.options, "map": str(p)}), "none", (0,))
            for p in ("scattered", a, b)]
    assert keys[0] == keys[1] == keys[2]
    b.write_text(b.read_text().replace("..#", ".#.", 1))
    assert swc.cell_key(grid.with_(options={**grid.options, "map": str(b)}), "none", (0,)) \
        != keys[0]


def test_the_shipped_maps_are_named_in_the_cli_too(tmp_path, capsys):
    for name in ("default", "scattered", "large"):
        assert main(["reproduce", "gridworld", "--map", name, "--dry-run",
                     "--out", str(tmp_path)]) == 0
    assert main(["worlds", "show", "gridworld", "--map", "large"]) == 0
    assert "'large.txt'" in capsys.readouterr().out


# ---- running: outputs, workers, resuming ----------------------------------------------------

def test_the_outputs_are_a_tidy_table_and_a_summary(small):
    path, out = small
    lines = (out / "metrics.csv").read_text().splitlines()
    assert lines[0] == ("case,transfer_tau,map,noise,condition,metric,value,ci_low,ci_high,"
                        "p_value,p_holm,ci_method")
    rows = [ln.split(",") for ln in lines[1:]]
    settings_seen = {tuple(r[:4]) for r in rows}
    assert len(settings_seen) == 6
    assert ("taxi", "", "", "0.2") in settings_seen  # a key a setting lacks: empty
    assert any(r[4] == "hierarchy" and r[5] == "jumpstart" for r in rows)
    summary = (out / "summary.md").read_text()
    assert "6 settings" in summary and "`hierarchy` jumpstart" in summary
    # 6 settings x 2 blocks x 2 conditions; 4 distinct sources (2 maps, 2 noises)
    assert len(list((out / "cells").glob("*.npz"))) == 24
    assert len(list((out / "sources").glob("*.pkl"))) == 4


def test_the_figures_show_each_metric_against_the_swept_key(tmp_path):
    text = ("case = 'taxi'\nruns = 3\nepisodes = 15\nsource_episodes = 100\n"
            "greedy_episodes = 2\ntransfer_tau = [1.0, 0.1]\n"
            "[sweep]\nresamples = 20\n")
    swr.run_sweep(sw.parse_sweep(text), tmp_path, jobs=1)
    figs = {p.name for p in (tmp_path / "figures").iterdir()}
    for metric in ("jumpstart", "total_reward_gain", "final_performance_diff"):
        assert {f"{metric}_vs_transfer_tau.png", f"{metric}_vs_transfer_tau.pdf"} <= figs
    assert not any("_vs_case" in f for f in figs)  # one case: nothing to compare


def test_any_number_of_workers_gives_the_same_bytes_and_a_rerun_computes_nothing(small,
                                                                                 tmp_path):
    path, out = small
    serial = tmp_path / "serial"
    res = swr.run_sweep(sw.load_sweep(path), serial, jobs=1)
    assert res.computed_cells == 24 and res.computed_sources == 4
    assert (serial / "metrics.csv").read_bytes() == (out / "metrics.csv").read_bytes()
    for p in (out / "cells").glob("*.npz"):
        a, b = np.load(p), np.load(serial / "cells" / p.name)
        assert all(np.array_equal(a[k], b[k]) for k in a.files)
    again = swr.run_sweep(sw.load_sweep(path), serial, jobs=2)
    assert again.computed_cells == 0 and again.computed_sources == 0
    assert (serial / "metrics.csv").read_bytes() == (out / "metrics.csv").read_bytes()


def test_a_partial_sweep_resumes_and_overwrite_recomputes(small, tmp_path):
    path, out = small
    part = tmp_path / "part"
    shutil.copytree(out, part)
    cells = sorted((part / "cells").glob("*.npz"))
    for p in cells[::3]:
        p.unlink()
    cells[1].write_bytes(b"damaged")  # a damaged cell is recomputed, never trusted
    kept = {p.name: p.stat().st_mtime_ns for p in (part / "cells").glob("*.npz")
            if p != cells[1]}
    res = swr.run_sweep(sw.load_sweep(path), part, jobs=2)
    assert res.computed_cells == len(cells[::3]) + 1 and res.computed_sources == 0
    assert all((part / "cells" / n).stat().st_mtime_ns == t for n, t in kept.items())
    assert (part / "metrics.csv").read_bytes() == (out / "metrics.csv").read_bytes()
    res = swr.run_sweep(sw.load_sweep(path), part, jobs=2, overwrite=True)
    assert res.computed_cells == 24 and res.computed_sources == 4


def test_settings_that_share_cells_compute_them_once(tmp_path):
    text = ("case = 'taxi'\nruns = [2, 4]\nepisodes = 10\nsource_episodes = 100\n"
            "greedy_episodes = 2\n[sweep]\nresamples = 20\nblock_runs = 2\nfigures = false\n")
    res = swr.run_sweep(sw.parse_sweep(text), tmp_path, jobs=1)
    assert len(res.cells) == 1 * 2 + 2 * 2 and res.computed_cells == 4  # blocks x conditions
    rows = (tmp_path / "metrics.csv").read_text().splitlines()[1:]
    assert {r.split(",")[1] for r in rows} == {"2", "4"}


def test_more_runs_reuse_the_finished_blocks(small, tmp_path):
    path, out = small
    more = tmp_path / "more"
    shutil.copytree(out, more)
    text = path.read_text().replace("runs = 4", "runs = 6")
    res = swr.run_sweep(sw.parse_sweep(text), more, jobs=1, reduce=False)
    assert res.computed_cells == 6 * 2  # one more block of 2 runs per setting and condition


def test_a_setting_gives_the_numbers_of_reproduce(small, tmp_path):
    path, out = small
    s = sw.load_sweep(path)
    setting = s.settings[1]  # gridworld, tau 1.0, map scattered
    from fconcepts.reproduce import run_case

    res = run_case(setting.config, tmp_path, jobs=1, figures=False)
    gathered = swr.gather(s, swr.Store(out), swc.plan(s)[0])[1][1]
    for c in setting.config.conditions:
        for f, arr in res.data[c].items():
            np.testing.assert_array_equal(gathered[c][f], arr, err_msg=f"{c}/{f}")


def test_ray_backend_without_ray_says_how_to_install_it(small, tmp_path):
    path, _ = small
    code = ("import sys; sys.modules['ray'] = None; from fconcepts.cli import main; "
            f"sys.exit(main(['sweep', {str(path)!r}, '--backend', 'ray', '--out', "
            f"{str(tmp_path / 'o')!r}]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert "pip install 'functional-concepts[ray]'" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_dry_run_says_what_would_run(small, capsys):
    path, _ = small
    assert main(["sweep", str(path), "--dry-run", "--out", "nowhere"]) == 0
    assert "6 settings, 4 sources, 24 cells" in capsys.readouterr().out
    assert not Path("nowhere").exists()


def test_a_bad_value_inside_a_setting_names_the_setting():
    with pytest.raises(InputError, match="case 'taxi' .*noise = 2.0"):
        sw.parse_sweep("case = 'taxi'\nnoise = [0.1, 2.0]\n")
