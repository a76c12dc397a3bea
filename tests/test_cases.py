"""The case registry from a user's side: a case in one's own module (``module:name``), one
offered by an installed package (entry point), clear errors, ``worlds show`` and ``worlds list``
on it, its own learner, the docs' FrozenLake example, and the report of a case without paper
numbers or picture."""

import importlib
import re
import sys
import textwrap
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fconcepts import cases
from fconcepts.cli import main
from fconcepts.errors import InputError
from fconcepts.worlds import make_case, make_world

# A user's own module: a corridor of n cells, walk right to the goal.
CHAIN = '''
import numpy as np
from dataclasses import replace

from fconcepts.cases import Case, CaseOption
from fconcepts.learning import LearnerConfig
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld


def build(n=5, step=-1.0, goal=10.0):
    n = int(n)
    s = np.arange(n)
    nxt = np.stack([np.maximum(s - 1, 0), np.minimum(s + 1, n - 1)], axis=1)
    rew = np.full((n, 2), float(step))
    term = np.zeros((n, 2), bool)
    rew[n - 2, 1], term[n - 2, 1] = goal, True
    nxt[n - 1], rew[n - 1], term[n - 1] = n - 1, 0.0, True  # the goal, absorbing
    start = np.zeros(n)
    start[0] = 1.0
    world = FiniteWorld.from_deterministic(nxt, rew, term, start, name=f"chain[{n}]")
    return world, {"source": Perception.from_readings(s[:, None], name="source"),
                   "target": Perception.from_readings((n - 1 - s)[:, None], name="target")}


def text(state=None, n=5, **_):
    return "".join("A" if i == state else "." for i in range(int(n) - 1)) + "G"


case = Case(name="chain", description="a corridor to a goal", build=build,
            options={"n": CaseOption("cells", kind="int"),
                     "step": CaseOption("reward of a step", kind="float"),
                     "goal": CaseOption("reward of the goal", kind="float")},
            thresholds=(0.1, 0.5), source_episodes=50, action_names=("left", "right"),
            text=text)
tuned = replace(case, name="tuned", learner=LearnerConfig(tau_scale=1e-4, tau_min=1e-5))


def make():
    return case


not_a_case = 42
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """``write(name, source)`` puts a module of the user's own on sys.path; the registry and
    the imported modules are restored afterwards."""
    written = []

    def write(name, source=CHAIN):
        (tmp_path / f"{name}.py").write_text(textwrap.dedent(source))
        monkeypatch.syspath_prepend(str(tmp_path))
        importlib.invalidate_caches()
        written.append(name)
        return name

    monkeypatch.setattr(cases, "_REGISTRY", {})
    yield write
    for name in written:
        sys.modules.pop(name, None)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_module_name_case(user_module):
    mod = user_module("fc_user_chain")
    case = cases.get(f"{mod}:case")
    assert isinstance(case, cases.Case) and case.name == "chain"
    assert case.title == "case 'chain'" and case.defaults() == {"n": 5, "step": -1.0,
                                                                  "goal": 10.0}
    assert cases.get(f"{mod}:case") is case  # loaded once
    assert cases.get(f"{mod}:make").name == "chain"  # a function returning a Case
    world, perceptions = case.make(n=6)
    assert world.n_states == 6 and perceptions["target"].n_ids == 6
    assert make_world(f"{mod}:case", n=4).n_states == 4
    assert make_case(f"{mod}:case")[0].name == "chain[5]"
    assert cases.get(f"{mod}:tuned").learner.tau_min == 1e-5  # a case's own learner
    # strings (a command line, a JSON file) are read by each option's kind
    assert case.resolve({"n": "7", "step": "0.5"}) == {"n": 7, "step": 0.5, "goal": 10.0}
    with pytest.raises(InputError, match="case 'chain': n must be an integer, got 'x'"):
        case.resolve({"n": "x"})
    flag = cases.CaseOption("slippery ice", kind="bool")
    assert [flag.parse(t) for t in ("false", "No", "1", "on")] == [False, False, True, True]
    with pytest.raises(InputError, match="--slippery must be true or false, got 'maybe'"):
        flag.parse("maybe", "--slippery")


def test_clear_errors_for_bad_user_cases(user_module):
    mod = user_module("fc_user_errors")
    user_module("fc_user_broken", "import fc_no_such_dependency\n")
    with pytest.raises(InputError, match="module 'fc_nowhere' not found"):
        cases.get("fc_nowhere:case")
    with pytest.raises(InputError, match="imports 'fc_no_such_dependency', which is not"):
        cases.get("fc_user_broken:case")
    with pytest.raises(InputError, match=f"module '{mod}' has no 'nothing'"):
        cases.get(f"{mod}:nothing")
    with pytest.raises(InputError, match=r"is not a fconcepts.cases.Case \(got int\)"):
        cases.get(f"{mod}:not_a_case")
    with pytest.raises(InputError, match="write a user case as module:name"):
        cases.get(f"{mod}:")
    with pytest.raises(InputError, match="unknown case 'maze'.*module:name"):
        cases.get("maze")
    with pytest.raises(InputError, match="takes no option map; its options are n, step, goal"):
        cases.get(f"{mod}:case").make(map="x.txt")
    with pytest.raises(InputError, match="world must be one of gridworld, taxi"):
        make_case("maze")


def test_entry_point_case_from_an_installed_package(user_module, tmp_path, capsys):
    """A real ``*.dist-info/entry_points.txt`` on sys.path, read by importlib.metadata."""
    mod = user_module("fc_ep_chain")
    dist = tmp_path / "fc_ep_demo-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fc-ep-demo\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[fconcepts.cases]\nchain = {mod}:make\n"
                                           f"misnamed = {mod}:case\n")
    assert {"gridworld", "taxi", "chain"} <= set(cases.names())
    assert cases.builtin_names() == ("gridworld", "taxi")
    case = cases.get("chain")
    assert case.name == "chain" and cases.get("chain") is case
    with pytest.raises(InputError, match="entry point 'misnamed' .* a case named 'chain'"):
        cases.get("misnamed")
    code, out, _ = run(capsys, "worlds", "list")
    assert code == 0
    assert re.search(r"^chain +a corridor to a goal$", out, flags=re.M)
    assert "5 world states, 2 actions (left, right); perceptions: source 5 ids" in out
    assert re.search(r"^misnamed +cannot be loaded: entry point 'misnamed'", out, flags=re.M)
    code, out, _ = run(capsys, "worlds", "show", "chain", "--n", "3")
    assert code == 0 and "world: chain[3]" in out


def test_worlds_show_user_case(user_module, capsys):
    mod = user_module("fc_show_chain")
    code, out, _ = run(capsys, "worlds", "show", f"{mod}:case", "--n", "6", "--step", "-0.5",
                       "--state", "2")
    assert code == 0
    lines = out.splitlines()
    assert lines[:2] == ["world: chain[6]", "..A..G"]
    assert "world states: 6 (5 decision states, 1 start states)" in out
    assert "actions: 2 (left, right); outcomes: 12" in out  # no noise option: no noise shown
    assert "case options: n=6, step=-0.5, goal=10.0" in out
    assert "learner: the paper's (alpha 0.1, gamma 0.9, temperature 2 at the first" in out
    assert "perception 'target': 5 world states -> 5 ids; no aliasing" in out
    assert "warning" not in out
    code, out, _ = run(capsys, "worlds", "show", f"{mod}:case", "--option", "n=3")
    assert code == 0 and "world: chain[3]" in out


@pytest.mark.parametrize(("flags", "message"), [
    (["--map", "x.txt"], "--map applies to the grid world only; case 'chain' takes no option "
                         "--map; its options are --n, --step, --goal"),
    (["--rewards", "paper"], "--rewards applies to the grid world and the taxi only"),
    (["--speed", "3"], "case 'chain' takes no option --speed; its options are --n"),
    (["--n", "three"], "argument --n: --n must be an integer, got 'three'"),
    (["--option", "n=abc"], "--option n must be an integer, got 'abc'"),
    (["--option", "colour=red"], "case 'chain' takes no option colour"),
    (["--png", "x.png"], "--png: case 'chain' has no picture"),
    (["--state", "9"], "--state must be a world state in [0, 5)"),
])
def test_worlds_show_user_case_bad_flags_exit_2(user_module, capsys, flags, message):
    mod = user_module("fc_flags_chain")
    code, out, err = run(capsys, "worlds", "show", f"{mod}:case", *flags)
    assert code == 2 and out == ""
    assert err.startswith("fconcepts: error: ") and message in err


def test_worlds_show_missing_module_exits_2(capsys):
    code, _, err = run(capsys, "worlds", "show", "fc_nowhere:case")
    assert code == 2 and "module 'fc_nowhere' not found" in err


def test_worlds_show_help_lists_the_case_options(user_module, capsys):
    mod = user_module("fc_help_chain")
    with pytest.raises(SystemExit) as exc:
        main(["worlds", "show", f"{mod}:case", "--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0
    assert "reward of a step (default: -1.0)" in out and "--png OUT" in out


def test_worlds_show_prints_the_reward_scale_warning(user_module, capsys):
    """A reward of 0.001 a step: the paper's learner warns, the case's own does not."""
    mod = user_module("fc_scale_chain")
    tiny = ["--step", "0.001", "--goal", "0.001"]
    code, out, _ = run(capsys, "worlds", "show", f"{mod}:case", *tiny)
    assert code == 0
    assert "warning: reward scale: the softmax stays near uniform in chain[5]" in out
    code, out, _ = run(capsys, "worlds", "show", f"{mod}:tuned", *tiny)
    assert code == 0 and "learner: the case's own" in out and "warning" not in out
    for name in ("gridworld", "taxi"):
        code, out, _ = run(capsys, "worlds", "show", name)
        assert code == 0 and "warning" not in out


def _docs_module(tmp_path):
    """The FrozenLake case of docs/worlds.md, written out as the user would."""
    docs = (Path(__file__).resolve().parents[1] / "docs" / "worlds.md").read_text()
    block, = [b for b in re.findall(r"```python\n(.*?)```", docs, flags=re.S)
              if b.startswith("# frozen_cases.py")]
    (tmp_path / "frozen_cases.py").write_text(block)


def test_docs_frozenlake_case(user_module, tmp_path, capsys):
    _docs_module(tmp_path)
    user_module("frozen_cases", (tmp_path / "frozen_cases.py").read_text())
    case = cases.get("frozen_cases:frozen")
    world, perceptions = case.make(slippery=False)
    assert world.n_states == 16 and world.n_actions == 4
    # its own success predicate: the goal, not the holes (which end episodes too)
    assert world.success_rule == "the goal G reached"
    assert world.success_states().tolist() == [15]
    assert world.terminal.sum() > world.success.sum() > 0
    for p in perceptions.values():
        assert not p.aliasing().has_aliasing
    assert cases.reward_scale_warning(world) is not None  # the paper's temperatures
    assert cases.reward_scale_warning(world, case.learner) is None  # the case's own
    code, out, _ = run(capsys, "worlds", "show", "frozen_cases:frozen", "--slippery", "false",
                       "--state", "5")
    assert code == 0
    assert out.splitlines()[1:3] == ["SFFF", "F@FH"]
    assert "case options: map_name=4x4, slippery=False" in out
    assert "learner: the case's own" in out and "warning" not in out


def test_report_of_a_case_without_paper_numbers_or_picture(user_module, tmp_path):
    """No paper numbers: "not reported" columns; no drawing: no map.png; no 3-D figures."""
    from fconcepts.evaluation import GreedyCheck
    from fconcepts.functional import points_from_qtable
    from fconcepts.hierarchy import Hierarchy
    from fconcepts.learning import LearnerConfig
    from fconcepts.report import write_report

    mod = user_module("fc_report_chain")
    world, perceptions = cases.get(f"{mod}:case").make()
    rng = np.random.default_rng(0)
    Q = rng.normal(size=(5, 2))
    points = points_from_qtable(Q, np.ones((5, 2)), np.ones((5, 2), np.int64))
    greedy = GreedyCheck(1.0, 7.0, 4.0, 10)
    source = SimpleNamespace(hierarchy=Hierarchy.build(points, (0.1, 0.5)), Q=Q, n_cut=0,
                             greedy=greedy, optimal=greedy, n_points=5, n_dropped=0)
    runs, episodes = 4, 12

    def condition(shift):
        return {"returns": rng.normal(shift, 1.0, (runs, episodes)),
                "lengths": np.full((runs, episodes), 4), "cut": np.zeros((runs, episodes), bool),
                "advised": np.ones((runs, episodes), np.int64),
                "advised_optimal": np.zeros((runs, episodes), np.int64)}

    cfg = SimpleNamespace(case=f"{mod}:case", runs=runs, episodes=episodes, seed=3,
                          source_episodes=50, learner=LearnerConfig(), options={"n": 5},
                          seeds_line=lambda: "development seeds (root seed 3)",
                          spec=SimpleNamespace(name="chain"),
                          seeds=SimpleNamespace(bootstrap=lambda: 0))
    result = SimpleNamespace(config=cfg, source=source, folder=tmp_path, seconds=1.0,
                             optimal=None, data={"none": condition(0.0),
                                                 "hierarchy": condition(1.0)},
                             not_applicable={})
    report = write_report(result, world, perceptions, figures=True).read_text()
    assert report.startswith("# chain: reproduction")
    assert "| 1 | 0.1 |" in report and "| not reported |" in report
    assert "the paper: not reported" in report
    assert "## Episodes to reach x % of max reward\n" in report
    assert "The paper has no such table for this case." in report
    assert "Mean return over episodes 1-10" in report and "of the last 12 episodes" in report
    assert (tmp_path / "curves.png").exists() and not (tmp_path / "map.png").exists()
    assert not (tmp_path / "functional_points.png").exists()


def test_replace_keeps_a_case_valid():
    base = cases.get("gridworld")
    assert replace(base, name="grid2").options == base.options
    with pytest.raises(InputError, match="without ':'"):
        replace(base, name="a:b")
    with pytest.raises(InputError, match="draw must be a fconcepts.cases.Drawing"):
        replace(base, draw=lambda *a: None)
    with pytest.raises(InputError, match="option kind must be one of"):
        cases.CaseOption("x", kind="colour")
