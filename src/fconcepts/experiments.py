"""The paper's protocol (section 7; SPEC 8): a source learns, its concepts are built, and the
target learns with and without transfer, many independent runs of each.

Seeds: one root ``SeedSequence(seed)`` spawns the source's seed and one seed per run; run k of
every condition uses run k's seed (paired runs), so results do not depend on the number of jobs
or on the order in which runs finish. Runs are spread over processes by :mod:`fconcepts.runner`.
"""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from fconcepts import cases, seeding
from fconcepts.clustering import ALGORITHMS, CONCEPT_UNCERTAINTIES, ORDERS
from fconcepts.conditions import CHOSEN, CONDITIONS, MAPPING_FREE
from fconcepts.conditions_base import CaseContext, ConditionParams
from fconcepts.errors import require
from fconcepts.evaluation import GreedyCheck, greedy_check, optimal_actions  # noqa: F401 (API)
from fconcepts.functional import points_from_qtable
from fconcepts.hierarchy import ACTION_VALUES, Hierarchy, check_thresholds
from fconcepts.learning import LearnerConfig, QLearner
from fconcepts.perception import Perception
from fconcepts.seeding import Seeds
from fconcepts.source_model import SourceModel
from fconcepts.worlds.base import FiniteWorld

log = logging.getLogger(__name__)

PAPER_CONDITIONS = ("none", "hierarchy")
TARGET_IDS = ("permuted", "world")
# the world options of protocols written before the case registry (config.json version 1)
_OLD_OPTIONS = {"noise": None, "map": None, "rewards": "paper"}


@dataclass(frozen=True)
class ProtocolConfig:
    """Every parameter of one case study's protocol; saved as ``config.json``.

    Parameters
    ----------
    case : str
        The case study: a registered name (``gridworld``, ``taxi``) or ``module:name``
        (:mod:`fconcepts.cases`).
    runs : int
        Independent target runs per condition (paper: 500).
    episodes : int
        Episodes per run (paper: 500).
    seed : int
        Root seed of the source and of every run (:mod:`fconcepts.seeding`).
    source_episodes : int
        Episodes the source learns (0: the case's default).
    thresholds : tuple of float
        BSAS thresholds, one level each (empty: the case's list, the paper's for its cases).
    learner : LearnerConfig
        Parameters of both agents (None: the case's own, else the paper's).
    options : dict
        The case's world options (``noise``, ``map``, ...; missing ones take the case's
        defaults).
    conditions : tuple of str
        Target conditions to run.
    order : {"given", "shuffle"}
        Order in which BSAS takes the points (SPEC 5).
    algorithm : {"bsas", "mbsas"}
        Clustering algorithm (SPEC 5).
    action_values : {"inherit", "centre"}
        What a concept above level 1 acts on (SPEC 6).
    concept_uncertainty : {"spread", "spread+centre"}
        A concept's uncertainty (SPEC 6).
    transfer_tau : float or None
        A separate temperature for advised choices (None: the learner's).
    concepts : str or None
        A concept file to transfer instead of the source's own clustering (the source still
        learns, for the report).
    source_seed : int or None
        A separate seed for the source (None: spawned from ``seed``), so that several sources
        can be compared on the same paired target runs.
    order_seed : int or None
        Seed of the shuffled BSAS order (None: ``seed``).
    greedy_episodes : int
        Roll-outs of each run's final greedy policy (argmax of the target's own Q).
    target_ids : {"permuted", "world"}
        How the target's ids are numbered (SPEC 1): by a seeded permutation unrelated to the
        world's state order and the source's ids, or in the case's own order. Every result is
        invariant under it; the permutation only makes index confusions between the two
        agents' tables impossible to pass off as transfer.
    target_id_seed : int or None
        Seed of that permutation (None: the root seed).
    evaluation : int or None
        Run the evaluation protocol ``K`` (SPEC 10): root and source seeds from the range
        reserved for evaluation (:func:`fconcepts.seeding.evaluation`), never used by
        development. None: development, whose seeds must lie below that range.
    condition_params : ConditionParams
        The parameters of the conditions.
    """

    case: str
    runs: int = 500
    episodes: int = 500
    seed: int = 0
    source_episodes: int = 0
    thresholds: tuple[float, ...] = ()
    learner: LearnerConfig | None = None
    options: dict[str, Any] = field(default_factory=dict)
    conditions: tuple[str, ...] = PAPER_CONDITIONS
    order: str = field(default="given", metadata={"choices": ORDERS})
    algorithm: str = field(default="bsas", metadata={"choices": ALGORITHMS})
    action_values: str = field(default="inherit", metadata={"choices": ACTION_VALUES})
    concept_uncertainty: str = field(default="spread",
                                     metadata={"choices": CONCEPT_UNCERTAINTIES})
    transfer_tau: float | None = None
    concepts: str | None = None
    source_seed: int | None = None
    order_seed: int | None = None
    greedy_episodes: int = 100
    target_ids: str = field(default="permuted", metadata={"choices": TARGET_IDS})
    target_id_seed: int | None = None
    evaluation: int | None = None
    condition_params: ConditionParams = field(default_factory=ConditionParams)

    def __post_init__(self) -> None:
        spec = cases.get(self.case)
        for name in ("runs", "episodes", "greedy_episodes"):
            v = getattr(self, name)
            require(isinstance(v, int | np.integer) and v >= 1,
                    f"{name} must be an integer >= 1, got {v!r}")
        for name in ("seed", "source_seed", "order_seed", "target_id_seed"):  # seed required
            v = getattr(self, name)
            require((v is None and name != "seed") or (isinstance(v, int | np.integer)
                                                       and not isinstance(v, bool) and v >= 0),
                    f"{name} must be a non-negative integer, got {v!r}")
        self._check_seed_ranges()
        require(self.source_episodes >= 0, "source_episodes must be >= 0")
        require(self.transfer_tau is None or (np.isfinite(self.transfer_tau)
                                              and self.transfer_tau > 0),
                f"transfer tau must be positive, got {self.transfer_tau}")
        unknown = [c for c in self.conditions if c not in CONDITIONS]
        require(len(self.conditions) >= 1,
                f"conditions must name at least one condition, e.g. none,hierarchy; choose "
                f"from {', '.join(CONDITIONS)}")
        require(not unknown, f"unknown condition(s) {unknown}: choose from "
                             f"{', '.join(CONDITIONS)}")
        require(len(set(self.conditions)) == len(self.conditions),
                f"conditions repeat: {self.conditions}")
        for f in fields(self):  # the fields with choices (their one home is the metadata)
            choices = f.metadata.get("choices")
            require(choices is None or getattr(self, f.name) in choices,
                    f"{f.name} must be one of {', '.join(choices or ())}, got "
                    f"{getattr(self, f.name)!r}")
        if not self.source_episodes:
            object.__setattr__(self, "source_episodes", spec.source_episodes)
        if not self.thresholds:
            object.__setattr__(self, "thresholds", spec.thresholds)
        object.__setattr__(self, "thresholds", check_thresholds(self.thresholds))
        object.__setattr__(self, "conditions", tuple(self.conditions))
        if self.learner is None:
            object.__setattr__(self, "learner", spec.learner or LearnerConfig())
        clash = sorted(set(spec.options) & set(self.__dataclass_fields__))
        require(not clash, f"case {spec.name!r}: option(s) {clash} clash with protocol "
                           "parameters of the same name; rename them in the case")
        object.__setattr__(self, "options", spec.resolve(self.options))

    def _check_seed_ranges(self) -> None:
        """Development seeds below the reserved range; evaluation seeds from it (SPEC 10)."""
        dev = seeding.DEVELOPMENT
        if self.evaluation is None:
            for name in ("seed", "source_seed", "order_seed", "target_id_seed"):
                v = getattr(self, name)
                require(v is None or v in dev,
                        f"{name} {v} lies in the range reserved for the evaluation protocol "
                        f"(>= {dev.stop}), which development never uses: choose a seed below "
                        f"{dev.stop}, or run the evaluation protocol with --evaluation K")
            return
        root, source = seeding.evaluation(self.evaluation)
        require(self.seed in (0, root),
                f"--evaluation {self.evaluation} sets the root seed ({root}); do not give "
                f"--seed {self.seed} with it")
        require(self.source_seed is None or seeding.is_evaluation_source(self.source_seed),
                f"--evaluation {self.evaluation}: source seed {self.source_seed} is not an "
                f"evaluation source seed ({seeding.EVALUATION_BASE} + 2 K + 1); leave "
                "--source-seed out to use this evaluation's own source")
        object.__setattr__(self, "seed", root)
        if self.source_seed is None:
            object.__setattr__(self, "source_seed", source)

    def seeds_line(self) -> str:
        """Which seeds the results come from, for the reports (SPEC 10)."""
        src = "spawned from the root" if self.source_seed is None else str(self.source_seed)
        if self.evaluation is None:
            return (f"development seeds (root seed {self.seed}, source seed {src}; "
                    f"development range 0..{seeding.DEVELOPMENT.stop - 1})")
        return (f"evaluation protocol {self.evaluation} (root seed {self.seed}, source seed "
                f"{src}; from the range reserved for evaluation, SPEC 10)")

    def chosen_lines(self) -> list[str]:
        """For the reports: the parameters of this protocol's conditions that were chosen by
        looking at results, and on what (SPEC 10)."""
        out = []
        for param, (conds, how) in CHOSEN.items():
            used = [c for c in self.conditions if c in conds]
            if used:
                out.append(f"`{param}` = {getattr(self.condition_params, param)!r} "
                           f"(used by {', '.join(used)}): chosen on {how}")
        if "mapping-free" in self.conditions:
            out.append(f"`mapping-free` = `{MAPPING_FREE}`: chosen on development root seed 0 "
                       "(200 runs of both cases) as the mapping-free condition with the highest "
                       "mean ratio of its jumpstart to oracle-state's (whose schedule, hand-over "
                       "and units it shares)")
        return out

    @property
    def spec(self) -> cases.Case:
        """The case study's record (:func:`fconcepts.cases.get`)."""
        return cases.get(self.case)

    @property
    def seeds(self) -> Seeds:
        """The protocol's random streams (:mod:`fconcepts.seeding`)."""
        return Seeds(self.seed, self.source_seed, self.order_seed, self.target_id_seed)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict; the case's world options sit at the top level beside the
        other parameters (``"noise": 0.1``), as in every config.json so far."""
        d = asdict(self)
        d.pop("options")
        d["thresholds"] = list(self.thresholds)
        d["conditions"] = list(self.conditions)
        d.update({k: str(v) if isinstance(v, os.PathLike) else v
                  for k, v in self.options.items()})
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ProtocolConfig:
        """Inverse of :meth:`to_dict` (the protocols of earlier versions included: they hold
        ``noise``, ``map`` and ``rewards`` whatever the case)."""
        d = dict(d)
        takes = cases.get(d["case"]).options
        options = {**d.pop("options", {}), **{k: d.pop(k) for k in list(d) if k in takes}}
        for k, default in _OLD_OPTIONS.items():  # an earlier version's option of another case
            if d.get(k, default) == default:
                d.pop(k, None)
        extra = sorted(set(d) - set(cls.__dataclass_fields__))
        require(not extra, f"unknown protocol parameter(s) {extra}")
        d["learner"] = LearnerConfig(**d.get("learner") or {})
        d["condition_params"] = ConditionParams(**d.get("condition_params", {}))
        d["thresholds"] = tuple(d.get("thresholds", ()))
        d["conditions"] = tuple(d.get("conditions", PAPER_CONDITIONS))
        return cls(**d, options=options)

    def with_(self, **changes: Any) -> ProtocolConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)


def make_case(cfg: ProtocolConfig) -> tuple[FiniteWorld, dict[str, Perception]]:
    """The world and the source and target perceptions of ``cfg.case``; the target's ids
    numbered by ``cfg.target_ids`` (SPEC 1: a seeded permutation by default)."""
    world, perceptions = cfg.spec.make(**cfg.options)
    if cfg.target_ids == "permuted":
        target = perceptions["target"]
        perceptions = {**perceptions,
                       "target": target.relabelled(ids=cfg.seeds.target_ids(target.n_ids))}
    return world, perceptions


def seeds(cfg: ProtocolConfig) -> tuple[np.random.SeedSequence, list[np.random.SeedSequence]]:
    """The source's seed and one seed per run (:class:`fconcepts.seeding.Seeds`)."""
    return cfg.seeds.source(), cfg.seeds.runs(cfg.runs)


@dataclass
class Source:
    """The trained source agent, its convergence check and its concept hierarchy.

    ``greedy`` and ``optimal`` roll out its greedy policy and the optimal one (value
    iteration) and count success by the world's predicate; ``steps`` is the number of steps it
    learned for (the sum of its episodes' lengths: the source's part of Taylor and Stone's
    "total time").
    """

    Q: np.ndarray
    U: np.ndarray
    C: np.ndarray
    returns: np.ndarray
    n_cut: int
    greedy: GreedyCheck
    optimal: GreedyCheck
    n_points: int
    n_dropped: int
    hierarchy: Hierarchy
    model: SourceModel | None = None  # its empirical model over its own ids (issue 7)
    steps: int = 0  # steps it learned for, the sum of its episode lengths


def train_source(cfg: ProtocolConfig, world: FiniteWorld,
                 perceptions: dict[str, Perception]) -> Source:
    """Step 1 of SPEC 7: the source learns, is checked, and its points are clustered."""
    source_seed = cfg.seeds.source()
    agent = QLearner(world, perceptions["source"].percept, cfg.learner)
    res = agent.learn(cfg.source_episodes, seed=source_seed, record_outcomes=True)
    model = SourceModel.from_outcome_counts(world, perceptions["source"].percept,
                                            res.outcome_counts, starts=res.start_counts)
    check_seed = cfg.seeds.source_check()
    greedy = greedy_check(world, perceptions["source"].percept, res.Q, seed=check_seed,
                          max_steps=cfg.learner.max_steps)
    q_star = world.value_iteration(cfg.learner.gamma) if cfg.learner.gamma < 1 else res.Q
    optimal = greedy_check(world, np.arange(world.n_states), q_star, seed=check_seed,
                           max_steps=cfg.learner.max_steps)
    points = points_from_qtable(res.Q, res.U, res.C)
    if cfg.concepts:
        from fconcepts.concept_files import load

        hierarchy = load(cfg.concepts)
        require(hierarchy.n_actions == world.n_actions,
                f"concept file {cfg.concepts} has {hierarchy.n_actions} actions, the "
                f"{cfg.spec.name} world {world.n_actions}: use a concept file of this world's "
                "agents")
    else:
        hierarchy = Hierarchy.build(points, cfg.thresholds, algorithm=cfg.algorithm,
                                    order=cfg.order,
                                    seed=cfg.seeds.order(),
                                    action_values=cfg.action_values,
                                    concept_uncertainty=cfg.concept_uncertainty)
    log.info("source: %d episodes, greedy success %.3f, %d points, %d levels",
             cfg.source_episodes, greedy.success_rate, points.n_points, hierarchy.n_levels)
    return Source(res.Q, res.U, res.C, res.returns, res.n_cut, greedy, optimal,
                  points.n_points, points.n_dropped, hierarchy, model, int(res.lengths.sum()))


# per-run outputs: the learner's (fields of its LearningResult), then the final greedy check's
LEARN_FIELDS = ("returns", "lengths", "cut", "advised", "advised_optimal", "level_advised",
                "level_optimal")
RUN_FIELDS = (*LEARN_FIELDS, "greedy_return", "greedy_success")




def case_context(cfg: ProtocolConfig, world: FiniteWorld, perceptions: dict[str, Perception],
                 source: Source) -> CaseContext:
    """What every run of the case shares (see :mod:`fconcepts.conditions`)."""
    return CaseContext(world, source.hierarchy, source.Q, source.U,
                       perceptions["source"].percept, perceptions["target"].percept,
                       cfg.transfer_tau, source.model, cfg.condition_params,
                       cfg.learner.gamma)


def run_one(cfg: ProtocolConfig, ctx: CaseContext, seed: np.random.SeedSequence,
            optimal: np.ndarray | None = None,
            conditions: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """Run k of every condition (or of ``conditions``), all from run k's seed (paired); a
    condition's run does not depend on which others are computed beside it. Returns flat arrays
    ``{condition}/{field}`` for each field of ``RUN_FIELDS``: per episode (episodes,), per
    hierarchy level (H + 1,) for ``level_*``, and (1,) for ``greedy_*``: the mean return and
    success rate of ``cfg.greedy_episodes`` roll-outs of the run's final greedy policy (the
    target's own Q; advice plays no part).

    ``optimal`` (world states, actions) only scores the advice; the agents never see it.
    """
    out: dict[str, np.ndarray] = {}
    for cond in cfg.conditions if conditions is None else conditions:
        setup = CONDITIONS[cond].setup(ctx, seed)
        agent = QLearner(ctx.world, ctx.target_percept, cfg.learner, q_init=setup.q_init)
        res = agent.learn(cfg.episodes, seed=seed, transfer=setup.transfer,
                          optimal=optimal if setup.transfer is not None else None,
                          reuse=setup.reuse, count_bonus=setup.count_bonus)
        g = greedy_check(ctx.world, ctx.target_percept, agent.Q, cfg.greedy_episodes,
                         seeding.greedy(seed), cfg.learner.max_steps)
        for f in LEARN_FIELDS:
            out[f"{cond}/{f}"] = getattr(res, f)
        out[f"{cond}/greedy_return"] = np.array([g.mean_return])
        out[f"{cond}/greedy_success"] = np.array([g.success_rate])
    return out
