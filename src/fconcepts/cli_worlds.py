"""``fconcepts worlds``: list the case studies and show one (map, sizes, aliasing, picture).

Every case comes from the registry (:mod:`fconcepts.cases`): the built-in ones, installed ones
(entry-point group ``fconcepts.cases``) and a user's own as ``module:name``. ``worlds show
CASE`` takes that case's world options as flags (``fconcepts worlds show CASE --help`` lists
them), besides ``--png``, ``--state`` and ``--option NAME=VALUE``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fconcepts import cases
from fconcepts.cli import parse_assignments, unknown_case
from fconcepts.errors import InputError, require
from fconcepts.perception import decision_states


def register(subparsers: Any) -> None:
    """Add the ``worlds`` command group (``list``, ``show``) to the CLI."""
    parser = subparsers.add_parser("worlds", help="the case-study worlds and perceptions",
                                   description="The case studies' worlds and perceptions.")
    sub = parser.add_subparsers(dest="worlds_command", metavar="SUBCOMMAND")
    sub.required = True
    p_list = sub.add_parser("list", help="list the cases, their sizes and perceptions")
    p_list.set_defaults(func=_cmd_list)
    p_show = sub.add_parser(
        "show", help="print a world's map, sizes and aliasing report",
        description="Print a case's world, sizes and aliasing report (and draw it).",
        epilog="The flags after CASE are --png OUT, --state S, --option NAME=VALUE and the "
               "case's world options: see 'fconcepts worlds show CASE --help'.")
    p_show.add_argument("world", metavar="CASE", type=_case_name,
                        help="a case: a built-in or installed one, or your own as module:name")
    p_show.add_argument("flags", nargs=argparse.REMAINDER, metavar="FLAGS",
                        help="--png, --state, and the case's options")
    p_show.set_defaults(func=_cmd_show)


def _case_name(text: str) -> str:
    """``text`` if it can name a case (``module:name`` is checked when it is loaded)."""
    why = unknown_case(text)
    if why is not None:
        raise argparse.ArgumentTypeError(why)
    return text


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are :class:`InputError` (one line, exit code 2)."""

    def error(self, message: str):
        raise InputError(f"{self.prog}: {message}")


def _option_type(spec: cases.CaseOption, flag: str):
    def parse(text: str) -> Any:
        try:
            return spec.parse(text, flag)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def _show_parser(name: str, case: cases.Case) -> argparse.ArgumentParser:
    """The flags of ``worlds show`` for ``case``: its world options and the common ones."""
    p = _Parser(prog=f"fconcepts worlds show {name}", description=case.description)
    p.add_argument("--png", metavar="OUT", default=None,
                   help="also write a PNG of the world and the target's view")
    p.add_argument("--state", type=int, default=None,
                   help="world state drawn in the PNG and printed (default: a fixed one)")
    defaults = case.defaults()
    for opt, spec in case.options.items():
        flag = f"--{opt.replace('_', '-')}"
        default = "" if defaults[opt] is None else f" (default: {defaults[opt]!r})"
        p.add_argument(flag, dest=f"option_{opt}", default=None, choices=spec.choices,
                       type=_option_type(spec, flag),
                       metavar=None if spec.choices else opt.upper(), help=spec.help + default)
    p.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                   help="a world option by name (the same as its flag)")
    return p


def _refuse(case: cases.Case, unknown: list[str]) -> None:
    """A clear error for flags ``case`` does not take, naming the cases that do."""
    flag = next((u for u in unknown if u.startswith("-")), None)
    takes = ", ".join(f"--{o.replace('_', '-')}" for o in case.options) or "none"
    if flag is None:
        raise InputError(f"case {case.name!r}: unexpected argument(s) {' '.join(unknown)}")
    opt = flag.lstrip("-").partition("=")[0].replace("-", "_")
    others = [c.title for c in _loadable() if opt in c.options and c.name != case.name]
    where = f"{flag} applies to {' and '.join(others)} only; " if others else ""
    raise InputError(f"{where}case {case.name!r} takes no option {flag}; its options are "
                     f"{takes} (and --png, --state, --option NAME=VALUE)")


def _loadable() -> list[cases.Case]:
    out = []
    for name in cases.names():
        try:
            out.append(cases.get(name))
        except InputError:
            continue  # a broken installed case: `worlds list` says why
    return out


def _options(case: cases.Case, ns: argparse.Namespace) -> dict[str, Any]:
    """The world options given as flags or as ``--option NAME=VALUE``."""
    opts = {o: getattr(ns, f"option_{o}") for o in case.options
            if getattr(ns, f"option_{o}") is not None}
    for name, value in parse_assignments(ns.option).items():
        spec = case.options.get(name)
        opts[name] = spec.parse(value, f"--option {name}") if spec is not None else value
    return opts


def _cmd_list(args: argparse.Namespace) -> int:
    env_ids = []
    for name in cases.names():
        try:
            case = cases.get(name)
            world, perceptions = case.make()
        except InputError as exc:
            print(f"{name:10s} cannot be loaded: {exc}")
            continue
        ids = ", ".join(f"{k} {p.n_ids} ids" for k, p in perceptions.items())
        actions = f" ({', '.join(case.action_names)})" if case.action_names else ""
        print(f"{name:10s} {case.description}")
        print(f"{'':10s} {world.n_states} world states, {world.n_actions} actions{actions}; "
              f"perceptions: {ids}")
        env_ids += [case.env_id] if case.env_id else []
    print("gymnasium envs: " + ", ".join(env_ids))
    print("your own case: fconcepts worlds show module:name (docs/worlds.md)")
    return 0


def _check_png(png: Path) -> None:
    require(png.parent.exists(), f"--png: output folder {str(png.parent)!r} does not exist")
    require(png.parent.is_dir(),
            f"--png: {str(png.parent)!r} is a file, not a folder; choose another path")
    require(not png.is_dir(), f"--png: {str(png)!r} is a folder; give a file name such as "
                              f"{str(png / 'world.png')!r}")


def _cmd_show(args: argparse.Namespace) -> int:
    case = cases.get(args.world)
    parser = _show_parser(args.world, case)
    ns, unknown = parser.parse_known_args(args.flags)
    if unknown:
        _refuse(case, unknown)
    if ns.png is not None:
        require(case.draw is not None, f"--png: case {case.name!r} has no picture (its record "
                                       "has no draw)")
        _check_png(Path(ns.png))
    options = case.resolve(_options(case, ns))
    world, perceptions = case.make(**options)
    if ns.state is not None:
        require(0 <= ns.state < world.n_states,
                f"--state must be a world state in [0, {world.n_states}), got {ns.state}")
    _print_world(case, options, world, perceptions, ns.state)
    if ns.png is not None:
        from fconcepts.worlds.render import save_world_png  # matplotlib only when asked

        print(f"wrote {save_world_png(ns.png, case, ns.state, **options)}")
    return 0


def _print_world(case: cases.Case, options: dict[str, Any], world, perceptions,
                 state: int | None) -> None:
    """The text picture, sizes, options, learner, aliasing and reward-scale warning."""
    from fconcepts.learning import LearnerConfig

    decisions = decision_states(world)
    print(f"world: {world.name}")
    if case.text is not None:
        print(case.text(state, **case.build_kwargs(options)))
    print(f"world states: {world.n_states} ({decisions.size} decision states, "
          f"{int((world.start > 0).sum())} start states)")
    names = f" ({', '.join(case.action_names)})" if case.action_names else ""
    noise = f"; action noise {options['noise']:g}" if "noise" in options else ""
    print(f"actions: {world.n_actions}{names}{noise}; outcomes: {world.n_outcomes}")
    if options:
        print("case options: " + ", ".join(f"{k}={'default' if v is None else v}"
                                           for k, v in options.items()))
    learner = case.learner or LearnerConfig()
    whose = "the case's own" if case.learner else "the paper's"
    print(f"learner: {whose} (alpha {learner.alpha:g}, gamma {learner.gamma:g}, temperature "
          f"{float(learner.temperature(0)):g} at the first episode, tau_min {learner.tau_min:g})")
    for key, perception in perceptions.items():
        print(f"perception {key}: {perception.n_ids} ids "
              f"({perception.aliasing(decisions).n_ids} over the decision states)")
    print("aliasing over all world states:")
    for perception in perceptions.values():
        print("  " + str(perception.aliasing()).replace("\n", "\n  "))
    print("aliasing over the decision states:")
    for perception in perceptions.values():
        print("  " + str(perception.aliasing(decisions)).replace("\n", "\n  "))
    warning = cases.reward_scale_warning(world, learner)
    if warning:
        print(f"warning: {warning}")
