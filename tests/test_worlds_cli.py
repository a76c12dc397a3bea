"""``fconcepts worlds list|show`` end to end through ``fconcepts.cli.main``."""

import pytest

from fconcepts.cli import main
from fconcepts.worlds import gridworld as gw


def run(capsys, *argv):
    code = main(["worlds", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_list(capsys):
    code, out, _ = run(capsys, "list")
    assert code == 0
    assert "gridworld" in out and "312 world states, 3 actions" in out
    assert "taxi" in out and "500 world states, 6 actions" in out
    assert "source 312 ids, target 312 ids" in out and "source 500 ids, target 500 ids" in out
    assert "fconcepts/GridWorld-v0, fconcepts/Taxi-v0" in out


def test_show_gridworld(capsys, tmp_path):
    png = tmp_path / "grid.png"
    code, out, _ = run(capsys, "show", "gridworld", "--png", str(png))
    assert code == 0
    assert gw.load_map().to_text() in out
    assert "map 'default' (10 rows x 10 columns, 78 free cells, goal at (x, y) = (9, 0))" in out
    assert "world states: 312 (308 decision states, 308 start states)" in out
    assert "actions: 3 (forward, turn left, turn right); action noise 0; outcomes: 936" in out
    assert "perception target: 312 ids (308 over the decision states)" in out
    assert "perception 'target': 308 world states -> 308 ids; no aliasing" in out
    assert out.count("no aliasing") == 4
    assert f"wrote {png}" in out and png.read_bytes()[:4] == b"\x89PNG"


def test_show_taxi(capsys):
    code, out, _ = run(capsys, "show", "taxi", "--rewards", "gymnasium", "--noise", "0",
                       "--state", "7")
    assert code == 0
    assert "world: taxi[gymnasium]" in out and "|T: | : :g|" in out
    assert "passenger at G, destination B" in out
    assert "world states: 500 (400 decision states, 300 start states)" in out
    assert "action noise 0; outcomes: 3000" in out
    assert "perception 'target': 400 world states -> 400 ids; no aliasing" in out
    code, out, _ = run(capsys, "show", "taxi")
    assert code == 0 and "action noise 0.1; outcomes: 18000" in out


def test_show_user_map_with_aliasing(capsys, tmp_path):
    path = tmp_path / "open.txt"
    path.write_text("\n".join(["......G"] + ["......."] * 6) + "\n")
    code, out, _ = run(capsys, "show", "gridworld", "--map", str(path), "--state", "0")
    assert code == 0
    assert "map 'open.txt' (7 rows x 7 columns, 49 free cells" in out
    assert out.splitlines()[1] == "^.....G"
    assert "perception 'target': 196 world states -> 100 ids; 36 aliased ids covering " \
           "132 world states" in out


@pytest.mark.parametrize(("argv", "message"), [
    (["show", "gridworld", "--map", "BAD"], "ragged: row 1 has 2 cells"),
    (["show", "gridworld", "--map", "MISSING"], "not found"),
    (["show", "taxi", "--map", "BAD"], "--map applies to the grid world only"),
    (["show", "taxi", "--state", "500"], "--state must be a world state in [0, 500)"),
    (["show", "taxi", "--noise", "1.5"], "noise must lie in [0, 1)"),
    (["show", "gridworld", "--rewards", "gymnasium"], "grid-world rewards must be 'paper'"),
    (["show", "gridworld", "--png", "NOFOLDER"], "does not exist"),
])
def test_bad_input_exits_2(capsys, tmp_path, argv, message):
    bad = tmp_path / "bad.txt"
    bad.write_text("..G\n..\n")
    subst = {"BAD": str(bad), "MISSING": str(tmp_path / "nope.txt"),
             "NOFOLDER": str(tmp_path / "no" / "x.png")}
    code, out, err = run(capsys, *[subst.get(a, a) for a in argv])
    assert code == 2
    assert err.startswith("fconcepts: error: ") and message in err


def test_unknown_world_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["worlds", "show", "maze"])
    assert exc.value.code == 2
    assert "invalid choice: 'maze'" in capsys.readouterr().err
