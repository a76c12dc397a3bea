"""The case registry: what a case study *is*, in one record per case.

A :class:`Case` names a world and its agents' perceptions (how to build them, with which
options), the paper's numbers where it has them (thresholds, concepts per level, functional
points), how long the source learns, the learning parameters of the case, and how the case is
drawn and named in reports. ``experiments``, ``reproduce``, ``report``, ``render``, ``gym_env``
and the command line read it; nothing else names a case.

A case is found by :func:`get`:

- a built-in name (``"gridworld"``, ``"taxi"``), each defined in its world's module;
- ``"module:attribute"``, a user's own case in an importable module (``fconcepts compare
  mypkg.cases:frozen``); the attribute is a :class:`Case` or a function returning one;
- a name offered by an installed package through the entry-point group ``fconcepts.cases``
  (``[project.entry-points."fconcepts.cases"] frozen = "mypkg.cases:frozen"``);
- a name given to :func:`register` in this process.

A new world is its own module plus one :func:`register` call (or one entry in
:data:`BUILTIN`). :func:`register_envs` registers the cases' Gymnasium envs (``import
fconcepts`` registers the built-in ones from :data:`BUILTIN_ENVS`, without importing the world
modules); :func:`reward_scale_warning` says when a world's rewards make a learner's softmax
temperatures meaningless.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from fconcepts.errors import InputError, require
from fconcepts.reward_scale import reward_scale_warning  # noqa: F401  (part of this API)

if TYPE_CHECKING:
    from fconcepts.learning import LearnerConfig
    from fconcepts.perception import Perception
    from fconcepts.worlds.base import FiniteWorld

#: The entry-point group through which installed packages offer cases.
ENTRY_POINT_GROUP = "fconcepts.cases"

#: Built-in cases: name -> "module:attribute" of their :class:`Case` (imported when asked).
BUILTIN = {
    "gridworld": "fconcepts.worlds.gridworld:CASE",
    "taxi": "fconcepts.worlds.taxi:CASE",
}
#: Built-in cases beyond the paper's (SPEC 9), known by name like :data:`BUILTIN` but not run
#: by ``all`` (the paper's case studies, :func:`builtin_names`).
BEYOND_PAPER = {
    "mountaincar": "fconcepts.worlds.mountaincar:CASE",
}
#: The built-in cases' Gymnasium envs, id -> entry point, as their records' ``env_id`` and
#: ``env_entry_point`` say (a test checks): ``import fconcepts`` registers them from here, so
#: that it imports no world module.
BUILTIN_ENVS = {
    "fconcepts/GridWorld-v0": "fconcepts.worlds.gridworld:GridWorldEnv",
    "fconcepts/Taxi-v0": "fconcepts.worlds.taxi:TaxiEnv",
}
#: The env of a case without an env class of its own: the case's world through a perception.
GENERIC_ENV = "fconcepts.worlds.gym_env:CaseEnv"
#: Truncation of the registered envs: the learner's step cap (SPEC 2), unless the case's own
#: learner has another.
MAX_EPISODE_STEPS = 1000
#: How a command-line value of each kind of option is read (see :meth:`CaseOption.parse`).
OPTION_KINDS = ("float", "int", "bool", "str", "path")
_TRUE, _FALSE = ("true", "yes", "1", "on"), ("false", "no", "0", "off")


@dataclass(frozen=True)
class CaseOption:
    """One option of a case's world (a keyword of its ``build`` function).

    Parameters
    ----------
    help : str
        One line for ``--help`` and the docs.
    param : str, optional
        The ``build`` parameter it sets (default: the option's own name).
    choices : tuple, optional
        The values allowed.
    kind : {"float", "int", "bool", "str", "path"}
        How a command-line value is read (:meth:`parse`).
    """

    help: str
    param: str | None = None
    choices: tuple[Any, ...] | None = None
    kind: str = "str"

    def __post_init__(self) -> None:
        require(self.kind in OPTION_KINDS,
                f"option kind must be one of {OPTION_KINDS}, got {self.kind!r}")

    def parse(self, text: str, name: str = "option") -> Any:
        """A command-line value as the option's kind: a number, a bool (true/false, yes/no,
        1/0, on/off) or the string itself; ``name`` is named in the error."""
        if self.kind in ("str", "path") or not isinstance(text, str):
            return text
        if self.kind == "bool":
            word = text.strip().lower()
            require(word in _TRUE + _FALSE, f"{name} must be true or false, got {text!r}")
            return word in _TRUE
        try:
            return int(text) if self.kind == "int" else float(text)
        except ValueError:
            what = "an integer" if self.kind == "int" else "a number"
            raise InputError(f"{name} must be {what}, got {text!r}") from None


@dataclass(frozen=True)
class Drawing:
    """How a case is drawn: ``worlds show --png``, the report's ``map.png`` and the envs'
    ``rgb_array`` frames (:mod:`fconcepts.worlds.render` lays the panels out). The functions
    import matplotlib only when called.

    Parameters
    ----------
    world : callable
        ``world(state, ax, **build_kwargs) -> Axes``: the world with the agent in ``state``.
    view : callable, optional
        ``view(state, ax, **build_kwargs) -> Axes``: the target's reading of ``state``, drawn
        beside the world (None: the world alone).
    default_state : callable, optional
        ``default_state(**build_kwargs) -> int``: the state drawn when none is chosen (None:
        the first state of the start distribution).
    height : float
        The figure's height in inches (room for captions under the panels).
    """

    world: Callable[..., Any]
    view: Callable[..., Any] | None = None
    default_state: Callable[..., int] | None = None
    height: float = 4.6


@dataclass(frozen=True)
class Case:
    """A case study: its world, its agents' perceptions, and the protocol's case-specific
    numbers.

    Parameters
    ----------
    name : str
        Its name on the command line and in results.
    description : str
        One line for ``fconcepts worlds list``.
    title : str, optional
        How prose names it ("the grid world"); default ``case '<name>'``.
    build : callable
        ``build(**options) -> (world, {"source": Perception, "target": Perception})``; its
        keyword defaults are the options' defaults (one home for each default).
    options : dict of str to CaseOption
        The world options a protocol may set (``noise``, ``map``, ...).
    thresholds : tuple of float
        The BSAS thresholds used when none are given (the paper's list for its cases).
    source_episodes : int
        Episodes the source learns by default (enough for a converged greedy policy).
    paper_concepts : tuple of int, optional
        The paper's concepts per level, shown beside ours.
    paper_points : int, optional
        The paper's number of functional points.
    learner : LearnerConfig, optional
        The case's own learning parameters (None: the paper's, :class:`LearnerConfig`).
    action_names : tuple of str
        One name per action.
    paper_figure, paper_table : str, optional
        The paper's learning-curve figure and episodes-to-threshold table of the case
        (e.g. ``"Fig. 6"``, ``"Table 1"``), named in reports.
    text : callable, optional
        ``text(state, **build_kwargs) -> str``: the world as text with the agent in world state
        ``state`` (None: no agent), for ``fconcepts worlds show`` and the envs' ``ansi`` mode.
    draw : Drawing, optional
        How the world (and the target's view) is drawn; None: no picture.
    concept_figures : bool
        Whether the report draws the concept figures (any number of actions; the 3-D sphere
        of the paper's Fig. 4 too for three).
    env_id : str, optional
        Its Gymnasium id (``fconcepts/Taxi-v0``), if it is registered as an env
        (:func:`register_envs`).
    env_entry_point : str, optional
        ``"module:Class"`` of its env; None: :data:`GENERIC_ENV` over this record.
    checks : callable, optional
        ``checks(result, world, perceptions, jobs=1) -> list of str``: the case's own checks
        after the runs (markdown lines; ``jobs``: the processes it may use), written to
        ``checks.md`` and appended to ``report.md`` by :func:`fconcepts.reproduce.run_case`
        (when it draws figures); None: none.
    """

    name: str
    description: str
    build: Callable[..., tuple[FiniteWorld, dict[str, Perception]]]
    title: str = ""
    options: dict[str, CaseOption] = field(default_factory=dict)
    thresholds: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4, 0.8)
    source_episodes: int = 5000
    paper_concepts: tuple[int, ...] | None = None
    paper_points: int | None = None
    learner: LearnerConfig | None = None
    action_names: tuple[str, ...] = ()
    paper_figure: str | None = None
    paper_table: str | None = None
    text: Callable[..., str] | None = None
    draw: Drawing | None = None
    concept_figures: bool = False
    env_id: str | None = None
    env_entry_point: str | None = None
    checks: Callable[..., list[str]] | None = None

    def __post_init__(self) -> None:
        require(isinstance(self.name, str) and self.name and ":" not in self.name,
                f"a case name must be a non-empty string without ':', got {self.name!r}")
        require(callable(self.build), f"case {self.name!r}: build must be callable")
        params = inspect.signature(self.build).parameters
        for opt, spec in self.options.items():
            require((spec.param or opt) in params,
                    f"case {self.name!r}: option {opt!r} is no keyword of its build function")
        require(len(self.thresholds) >= 1, f"case {self.name!r} needs default thresholds")
        require(int(self.source_episodes) >= 1,
                f"case {self.name!r}: source_episodes must be >= 1")
        require(self.draw is None or isinstance(self.draw, Drawing),
                f"case {self.name!r}: draw must be a fconcepts.cases.Drawing or None")
        require(self.learner is None or hasattr(self.learner, "temperature"),
                f"case {self.name!r}: learner must be a fconcepts.learning.LearnerConfig")
        if not self.title:
            object.__setattr__(self, "title", f"case {self.name!r}")

    def defaults(self) -> dict[str, Any]:
        """Every option with its default (the ``build`` function's keyword default)."""
        params = inspect.signature(self.build).parameters
        out = {}
        for opt, spec in self.options.items():
            default = params[spec.param or opt].default
            out[opt] = None if default is inspect.Parameter.empty else default
        return out

    def resolve(self, options: dict[str, Any] | None = None) -> dict[str, Any]:
        """``options`` checked against the case's and completed with the defaults; an option
        may also be named by its ``build`` parameter (``map_path`` for ``map``), and a string
        value (from a command line or a JSON file) is read by its kind
        (:meth:`CaseOption.parse`)."""
        options = self._by_option_name(options or {})
        unknown = sorted(set(options) - set(self.options))
        require(not unknown, f"case {self.name!r} takes no option {', '.join(unknown)}; its "
                             f"options are {', '.join(self.options) or 'none'}")
        for opt, value in options.items():
            options[opt] = value = self.options[opt].parse(value, f"case {self.name!r}: {opt}")
            choices = self.options[opt].choices
            require(choices is None or value is None or value in choices,
                    f"case {self.name!r}: {opt} must be one of {choices}, got {value!r}")
        return {**self.defaults(), **{k: v for k, v in options.items() if v is not None}}

    def _by_option_name(self, options: dict[str, Any]) -> dict[str, Any]:
        alias = {spec.param: opt for opt, spec in self.options.items()
                 if spec.param and spec.param not in self.options}
        out: dict[str, Any] = {}
        for key, value in options.items():
            opt = alias.get(key, key)
            if opt in out and value is None:  # None: the default, as if not given
                continue
            require(out.get(opt) is None, f"case {self.name!r}: option {opt} given twice (as "
                                          f"{opt} and as {key})")
            out[opt] = value
        return out

    def build_kwargs(self, options: dict[str, Any] | None = None) -> dict[str, Any]:
        """The keyword arguments of ``build`` (and of ``text`` and ``draw``) for ``options``
        (checked, defaults filled)."""
        return {(self.options[k].param or k): v for k, v in self.resolve(options).items()}

    def make(self, **options: Any) -> tuple[FiniteWorld, dict[str, Perception]]:
        """The world and the perceptions, with ``options`` (checked; defaults filled)."""
        world, perceptions = self.build(**self.build_kwargs(options))
        require(isinstance(perceptions, dict) and {"source", "target"} <= set(perceptions),
                f"case {self.name!r}: build must return (world, {{'source': ..., "
                "'target': ...}})")
        return world, perceptions


_REGISTRY: dict[str, Case] = {}


def register(case: Case) -> Case:
    """Make ``case`` known by its name in this process (a later one replaces it)."""
    require(isinstance(case, Case), f"register takes a fconcepts.cases.Case, got {case!r}")
    _REGISTRY[case.name] = case
    return case


def _import(ref: str, what: str) -> Case:
    """The case that ``module:attribute`` names (a Case, or a function returning one)."""
    module_name, _, attr = ref.partition(":")
    require(module_name and attr, f"{what}: write a user case as module:name, got {ref!r}")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and not (module_name + ".").startswith(exc.name + "."):
            raise InputError(f"{what}: module {module_name!r} imports {exc.name!r}, which is "
                             f"not installed ({exc})") from exc
        raise InputError(f"{what}: module {module_name!r} not found ({exc}); check the name and "
                         "that the module is importable (on sys.path or installed)") from exc
    try:
        obj = getattr(module, attr)
    except AttributeError:
        raise InputError(f"{what}: module {module_name!r} has no {attr!r}; name a Case "
                         "defined in it, as module:name") from None
    if not isinstance(obj, Case) and callable(obj):
        obj = obj()
    require(isinstance(obj, Case), f"{what}: {ref} is not a fconcepts.cases.Case (got "
                                   f"{type(obj).__name__})")
    return obj


def _entry_points() -> dict[str, Any]:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def get(name: str | Case) -> Case:
    """The case named ``name`` (see the module's docstring for the names it accepts)."""
    if isinstance(name, Case):
        return name
    require(isinstance(name, str) and name != "", f"a case is named by a string, got {name!r}")
    if name in _REGISTRY:
        return _REGISTRY[name]
    if name in BUILTIN or name in BEYOND_PAPER:
        return register(_import({**BUILTIN, **BEYOND_PAPER}[name], f"case {name!r}"))
    if ":" in name:
        case = _import(name, f"case {name!r}")
        _REGISTRY[name] = case
        return case
    eps = _entry_points()
    if name in eps:
        case = _import(eps[name].value, f"case {name!r} (entry point {eps[name].value})")
        require(case.name == name, f"entry point {name!r} of group {ENTRY_POINT_GROUP!r} gives "
                                   f"a case named {case.name!r}; name the entry point as the "
                                   "case (results are filed under the case's name)")
        return register(case)
    raise InputError(f"unknown case {name!r}: choose one of {', '.join(names())}, or name your "
                     "own as module:name (a fconcepts.cases.Case in an importable module)")


def names() -> tuple[str, ...]:
    """The names :func:`get` knows without a module path: built-in, registered, installed."""
    registered = [k for k in _REGISTRY if ":" not in k]  # not the module:name ones loaded
    return tuple(dict.fromkeys([*BUILTIN, *BEYOND_PAPER, *registered, *_entry_points()]))


def builtin_names() -> tuple[str, ...]:
    """The built-in cases (what ``all`` runs)."""
    return tuple(BUILTIN)


# -- Gymnasium envs ---------------------------------------------------------------------------

def env_registration(case: str | Case) -> dict[str, Any] | None:
    """The keywords of ``gymnasium.register`` for a case's env.

    Parameters
    ----------
    case : str or Case
        The case (:func:`get`).

    Returns
    -------
    dict or None
        ``id``, ``entry_point`` (the case's env class, else :data:`GENERIC_ENV` with the case
        as ``kwargs``) and ``max_episode_steps``; None when the case has no ``env_id``.
    """
    case = get(case)
    if case.env_id is None:
        return None
    steps = case.learner.max_steps if case.learner is not None else MAX_EPISODE_STEPS
    if case.env_entry_point is not None:
        return {"id": case.env_id, "entry_point": case.env_entry_point,
                "max_episode_steps": steps}
    return {"id": case.env_id, "entry_point": GENERIC_ENV, "kwargs": {"case": case},
            "max_episode_steps": steps}


def register_envs(*more: str | Case) -> tuple[str, ...]:
    """Register with Gymnasium the built-in cases' envs (:data:`BUILTIN_ENVS`, string entry
    points: no world module is imported), those of the cases :func:`register` was given, and
    those of ``more``; ids already registered are left alone.

    Parameters
    ----------
    *more : str or Case
        Further cases whose envs to register (names, ``module:name`` or records).

    Returns
    -------
    tuple of str
        The env ids of every case named (built-in, registered, given).
    """
    import gymnasium as gym

    specs = [{"id": i, "entry_point": ep, "max_episode_steps": MAX_EPISODE_STEPS}
             for i, ep in BUILTIN_ENVS.items()]
    specs += [s for c in (*_REGISTRY.values(), *more) if (s := env_registration(c))]
    for spec in specs:
        if spec["id"] not in gym.registry:
            gym.register(**spec)
    return tuple(dict.fromkeys(s["id"] for s in specs))

