"""``fconcepts worlds``: list the case studies and show one (map, sizes, aliasing, picture)."""

from __future__ import annotations

import argparse
import inspect
from pathlib import Path
from typing import Any

from fconcepts.errors import require
from fconcepts.perception import decision_states
from fconcepts.worlds import WORLD_NAMES, make_case
from fconcepts.worlds import gridworld as gw
from fconcepts.worlds import taxi as tx
from fconcepts.worlds.gym_env import ENV_IDS

_DESCRIPTIONS = {
    "gridworld": "paper 7.1: forward/turn left/turn right to the goal on an ASCII map",
    "taxi": "paper 7.2: Dietterich's taxi on Gymnasium's Taxi-v4 layout, action noise 0.1",
}
_ACTIONS = {"gridworld": gw.ACTION_NAMES, "taxi": tx.ACTION_NAMES}


def register(subparsers: Any) -> None:
    """Add the ``worlds`` command group (``list``, ``show``) to the CLI."""
    parser = subparsers.add_parser("worlds", help="the case-study worlds and perceptions",
                                   description="The paper's case-study worlds.")
    sub = parser.add_subparsers(dest="worlds_command", metavar="SUBCOMMAND")
    sub.required = True
    p_list = sub.add_parser("list", help="list the worlds, their sizes and perceptions")
    p_list.set_defaults(func=_cmd_list)
    p_show = sub.add_parser("show", help="print a world's map, sizes and aliasing report")
    p_show.add_argument("world", choices=WORLD_NAMES, help="the world")
    p_show.add_argument("--map", metavar="FILE", default=None,
                        help="grid world only: an ASCII map file ('#' obstacle, '.' free, "
                             "'G' goal); the shipped default map otherwise")
    p_show.add_argument("--png", metavar="OUT", default=None,
                        help="also write a PNG of the world and the target's view")
    p_show.add_argument("--state", type=int, default=None,
                        help="world state drawn in the PNG and printed (default: a fixed one)")
    p_show.add_argument("--noise", type=float, default=None,
                        help="action noise in [0, 1) (default: 0 grid world, 0.1 taxi)")
    p_show.add_argument("--rewards", choices=tx.REWARD_PRESETS, default=None,
                        help="reward preset (default: paper; 'gymnasium' is taxi only)")
    p_show.set_defaults(func=_cmd_show)


def _case_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`make_case` chosen on the command line."""
    opts: dict[str, Any] = {}
    if args.world == "taxi":
        require(args.map is None, "--map applies to the grid world only; drop it for taxi")
    else:
        opts["map_path"] = args.map
    if args.rewards is not None:
        opts["rewards"] = args.rewards
    if args.noise is not None:
        opts["noise"] = args.noise
    return opts


def _cmd_list(args: argparse.Namespace) -> int:
    for name in WORLD_NAMES:
        world, perceptions = make_case(name)
        ids = ", ".join(f"{k} {p.n_ids} ids" for k, p in perceptions.items())
        print(f"{name:10s} {_DESCRIPTIONS[name]}")
        print(f"{'':10s} {world.n_states} world states, {world.n_actions} actions "
              f"({', '.join(_ACTIONS[name])}); perceptions: {ids}")
    print("gymnasium envs: " + ", ".join(ENV_IDS))
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    if args.png is not None:
        png = Path(args.png)
        require(png.parent.exists(),
                f"--png: output folder {str(png.parent)!r} does not exist")
        require(png.parent.is_dir(),
                f"--png: {str(png.parent)!r} is a file, not a folder; choose another path")
        require(not png.is_dir(), f"--png: {str(png)!r} is a folder; give a file name such as "
                                  f"{str(png / 'world.png')!r}")
    opts = _case_options(args)
    world, perceptions = make_case(args.world, **opts)
    case = gw.gridworld_case if args.world == "gridworld" else tx.taxi_case
    noise = opts.get("noise", inspect.signature(case).parameters["noise"].default)
    grid = gw.load_map(args.map) if args.world == "gridworld" else None
    if args.state is not None:
        require(0 <= args.state < world.n_states,
                f"--state must be a world state in [0, {world.n_states}), got {args.state}")
    decisions = decision_states(world)
    if grid is not None:
        print(f"world: gridworld, map {grid.name!r} ({grid.shape[0]} rows x {grid.shape[1]} "
              f"columns, {grid.n_cells} free cells, goal at (x, y) = "
              f"({grid.goal[1]}, {grid.goal[0]}))")
        print(gw.gridworld_text(grid, args.state))
    else:
        print(f"world: {world.name}")
        print(tx.taxi_text(args.state))
    print(f"world states: {world.n_states} ({decisions.size} decision states, "
          f"{int((world.start > 0).sum())} start states)")
    print(f"actions: {world.n_actions} ({', '.join(_ACTIONS[args.world])}); "
          f"action noise {noise:g}; outcomes: {world.n_outcomes}")
    for key, perception in perceptions.items():
        print(f"perception {key}: {perception.n_ids} ids "
              f"({perception.aliasing(decisions).n_ids} over the decision states)")
    print("aliasing over all world states:")
    for perception in perceptions.values():
        print("  " + str(perception.aliasing()).replace("\n", "\n  "))
    print("aliasing over the decision states:")
    for perception in perceptions.values():
        print("  " + str(perception.aliasing(decisions)).replace("\n", "\n  "))
    if args.png is not None:
        from fconcepts.worlds.render import save_world_png  # matplotlib only when asked

        path = save_world_png(args.png, args.world, args.state, grid)
        print(f"wrote {path}")
    return 0
