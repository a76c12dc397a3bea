"""The paper's protocol (section 7; SPEC 8): a source learns, its concepts are built, and the
target learns with and without transfer, many independent runs of each.

Seeds: one root ``SeedSequence(seed)`` spawns the source's seed and one seed per run; run k of
every condition uses run k's seed (paired runs), so results do not depend on the number of jobs
or on the order in which runs finish. Runs are spread over processes by :mod:`fconcepts.runner`.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from fconcepts._kernels.evaluation import greedy_rollouts
from fconcepts.conditions import CONDITIONS, CaseContext
from fconcepts.errors import require
from fconcepts.functional import points_from_qtable
from fconcepts.hierarchy import Hierarchy
from fconcepts.identification import SourceModel
from fconcepts.learning import LearnerConfig, QLearner, rng_state, sensor_bundle, world_bundle
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld

log = logging.getLogger(__name__)

CASES = ("gridworld", "taxi")
PAPER_CONDITIONS = ("none", "hierarchy")

# The paper's threshold lists (section 7) and its concept counts per level (SPEC 8).
PAPER_THRESHOLDS = {
    "gridworld": (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9),
    "taxi": (0.02, 0.03, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.25, 0.35, 0.5, 0.7, 0.8, 0.9),
}
PAPER_CONCEPTS = {
    "gridworld": (274, 219, 159, 88, 36, 16, 12, 5, 3, 1),
    "taxi": (886, 743, 542, 346, 219, 162, 85, 45, 28, 13, 7, 4, 2, 1),
}
PAPER_POINTS = {"gridworld": None, "taxi": 1296}
# Source training length: enough for a converged greedy policy (checked and reported).
SOURCE_EPISODES = {"gridworld": 5000, "taxi": 20000}


@dataclass(frozen=True)
class ProtocolConfig:
    """Every parameter of one case study's protocol; saved as ``config.json``.

    Parameters
    ----------
    case : {"gridworld", "taxi"}
    runs, episodes : int
        Independent target runs per condition, and episodes per run (paper: 500, 500).
    seed : int
        Root seed of the source and of every run.
    source_episodes : int
        Episodes the source learns (0: the case's default).
    thresholds : tuple of float
        BSAS thresholds, one level each (empty: the paper's list for the case).
    learner : LearnerConfig
        Parameters of both agents (the paper's by default).
    noise : float or None
        Action noise (None: the case's default, 0 for the grid world, 0.1 for the taxi).
    map : str or None
        Grid-world map file (None: the package's map).
    rewards : str
        Taxi reward preset, ``"paper"`` or ``"gymnasium"``.
    conditions : tuple of str
        Target conditions to run.
    order, algorithm, action_values, concept_uncertainty : str
        Hierarchy options (SPEC 5, 6).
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
    """

    case: str
    runs: int = 500
    episodes: int = 500
    seed: int = 0
    source_episodes: int = 0
    thresholds: tuple[float, ...] = ()
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    noise: float | None = None
    map: str | None = None
    rewards: str = "paper"
    conditions: tuple[str, ...] = PAPER_CONDITIONS
    order: str = "given"
    algorithm: str = "bsas"
    action_values: str = "inherit"
    concept_uncertainty: str = "spread"
    transfer_tau: float | None = None
    concepts: str | None = None
    source_seed: int | None = None
    order_seed: int | None = None

    def __post_init__(self) -> None:
        require(self.case in CASES, f"unknown case {self.case!r}: choose one of {CASES}")
        for name in ("runs", "episodes"):
            v = getattr(self, name)
            require(isinstance(v, int | np.integer) and v >= 1,
                    f"{name} must be an integer >= 1, got {v!r}")
        require(isinstance(self.seed, int | np.integer) and self.seed >= 0,
                f"seed must be a non-negative integer, got {self.seed!r}")
        require(self.source_episodes >= 0, "source_episodes must be >= 0")
        unknown = [c for c in self.conditions if c not in CONDITIONS]
        require(len(self.conditions) >= 1,
                f"conditions must name at least one condition, e.g. none,hierarchy; choose "
                f"from {', '.join(CONDITIONS)}")
        require(not unknown, f"unknown condition(s) {unknown}: choose from "
                             f"{', '.join(CONDITIONS)}")
        require(len(set(self.conditions)) == len(self.conditions),
                f"conditions repeat: {self.conditions}")
        require(self.rewards in ("paper", "gymnasium"),
                f"rewards must be 'paper' or 'gymnasium', got {self.rewards!r}")
        if not self.source_episodes:
            object.__setattr__(self, "source_episodes", SOURCE_EPISODES[self.case])
        if not self.thresholds:
            object.__setattr__(self, "thresholds", PAPER_THRESHOLDS[self.case])
        th = tuple(float(t) for t in self.thresholds)
        require(all(t > 0 for t in th), f"thresholds must be positive, got {th}")
        require(all(a < b for a, b in zip(th, th[1:], strict=False)),
                f"thresholds must be strictly increasing, got {th}")
        object.__setattr__(self, "thresholds", th)
        object.__setattr__(self, "conditions", tuple(self.conditions))
        if self.noise is None:
            object.__setattr__(self, "noise", 0.1 if self.case == "taxi" else 0.0)
        require(0.0 <= self.noise < 1.0, f"noise must lie in [0, 1), got {self.noise}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict."""
        d = asdict(self)
        d["thresholds"] = list(self.thresholds)
        d["conditions"] = list(self.conditions)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ProtocolConfig:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        known = set(cls.__dataclass_fields__)
        extra = sorted(set(d) - known)
        require(not extra, f"unknown protocol parameter(s) {extra}")
        d["learner"] = LearnerConfig(**d.get("learner", {}))
        d["thresholds"] = tuple(d.get("thresholds", ()))
        d["conditions"] = tuple(d.get("conditions", PAPER_CONDITIONS))
        return cls(**d)

    def with_(self, **changes: Any) -> ProtocolConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)


def make_case(cfg: ProtocolConfig) -> tuple[FiniteWorld, dict[str, Perception]]:
    """The world and the source and target perceptions of ``cfg.case``."""
    if cfg.case == "gridworld":
        from fconcepts.worlds.gridworld import gridworld_case

        return gridworld_case(cfg.map, noise=cfg.noise)
    from fconcepts.worlds.taxi import taxi_case

    return taxi_case(noise=cfg.noise, rewards=cfg.rewards)


def seeds(cfg: ProtocolConfig) -> tuple[np.random.SeedSequence, list[np.random.SeedSequence]]:
    """The source's seed and one seed per run, spawned from the root seed."""
    source, runs = np.random.SeedSequence(cfg.seed).spawn(2)
    if cfg.source_seed is not None:
        source = np.random.SeedSequence(cfg.source_seed).spawn(1)[0]
    return source, runs.spawn(cfg.runs)


@dataclass
class GreedyCheck:
    """How good a greedy policy is: success rate and mean return over sampled episodes."""

    success_rate: float
    mean_return: float
    mean_length: float
    episodes: int


def greedy_check(world: FiniteWorld, percept: np.ndarray, Q: np.ndarray,
                 n_episodes: int = 2000, seed: int | np.random.SeedSequence = 0,
                 max_steps: int = 1000) -> GreedyCheck:
    """Roll out ``argmax Q`` from the start distribution (wraps the ``greedy_rollouts`` kernel)."""
    ret = np.zeros(n_episodes)
    length = np.zeros(n_episodes, np.int64)
    ok = np.zeros(n_episodes, np.bool_)
    greedy_rollouts(world_bundle(world), sensor_bundle(percept),
                    np.ascontiguousarray(Q, dtype=np.float64), n_episodes, max_steps,
                    rng_state(seed), ret, length, ok)
    return GreedyCheck(float(ok.mean()), float(ret.mean()), float(length.mean()), n_episodes)


@dataclass
class Source:
    """The trained source agent, its convergence check and its concept hierarchy."""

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


def train_source(cfg: ProtocolConfig, world: FiniteWorld,
                 perceptions: dict[str, Perception]) -> Source:
    """Step 1 of SPEC 7: the source learns, is checked, and its points are clustered."""
    source_seed, _ = seeds(cfg)
    agent = QLearner(world, perceptions["source"].percept, cfg.learner)
    res = agent.learn(cfg.source_episodes, seed=source_seed, record_outcomes=True)
    model = SourceModel.from_outcome_counts(world, perceptions["source"].percept,
                                            res.outcome_counts)
    check_seed = int(source_seed.generate_state(1)[0])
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
                f"{cfg.case} world {world.n_actions}: use a concept file of this world's agents")
    else:
        hierarchy = Hierarchy.build(points, cfg.thresholds, algorithm=cfg.algorithm,
                                    order=cfg.order,
                                    seed=cfg.seed if cfg.order_seed is None else cfg.order_seed,
                                    action_values=cfg.action_values,
                                    concept_uncertainty=cfg.concept_uncertainty)
    log.info("source: %d episodes, greedy success %.3f, %d points, %d levels",
             cfg.source_episodes, greedy.success_rate, points.n_points, hierarchy.n_levels)
    return Source(res.Q, res.U, res.C, res.returns, res.n_cut, greedy, optimal,
                  points.n_points, points.n_dropped, hierarchy, model)


def optimal_actions(world: FiniteWorld, gamma: float, tol: float = 1e-6) -> np.ndarray:
    """Optimal actions of every world state by value iteration, shape (S, m) bool.

    For measurement only (advice quality); no agent ever reads it.
    """
    q = world.value_iteration(gamma)
    return q >= q.max(axis=1, keepdims=True) - tol


# per-run outputs: the learner's (fields of its LearningResult), then the final greedy check's
LEARN_FIELDS = ("returns", "lengths", "cut", "advised", "advised_optimal", "level_advised",
                "level_optimal")
RUN_FIELDS = (*LEARN_FIELDS, "greedy_return", "greedy_success")
# Roll-outs of each run's final greedy policy (argmax of the target's own Q, no advice).
GREEDY_EPISODES = 100


def greedy_seed(seed: np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed of run k's final greedy roll-outs: one per run, shared by every condition
    (paired), apart from the learner's stream."""
    return np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, 0x67726479))


def case_context(cfg: ProtocolConfig, world: FiniteWorld, perceptions: dict[str, Perception],
                 source: Source) -> CaseContext:
    """What every run of the case shares (see :mod:`fconcepts.conditions`)."""
    return CaseContext(world, source.hierarchy, source.Q, source.U,
                       perceptions["source"].percept, perceptions["target"].percept,
                       cfg.transfer_tau, source.model)


def run_one(cfg: ProtocolConfig, ctx: CaseContext, seed: np.random.SeedSequence,
            optimal: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Run k of every condition, all from run k's seed (paired). Returns flat arrays
    ``{condition}/{field}`` for each field of ``RUN_FIELDS``: per episode (episodes,), per
    hierarchy level (H + 1,) for ``level_*``, and (1,) for ``greedy_*``: the mean return and
    success rate of ``GREEDY_EPISODES`` roll-outs of the run's final greedy policy (the
    target's own Q; advice plays no part).

    ``optimal`` (world states, actions) only scores the advice; the agents never see it.
    """
    out: dict[str, np.ndarray] = {}
    for cond in cfg.conditions:
        setup = CONDITIONS[cond].setup(ctx, seed)
        agent = QLearner(ctx.world, ctx.target_percept, cfg.learner, q_init=setup.q_init)
        res = agent.learn(cfg.episodes, seed=seed, transfer=setup.transfer,
                          optimal=optimal if setup.transfer is not None else None,
                          reuse=setup.reuse)
        g = greedy_check(ctx.world, ctx.target_percept, agent.Q, GREEDY_EPISODES,
                         greedy_seed(seed), cfg.learner.max_steps)
        for f in LEARN_FIELDS:
            out[f"{cond}/{f}"] = getattr(res, f)
        out[f"{cond}/greedy_return"] = np.array([g.mean_return])
        out[f"{cond}/greedy_success"] = np.array([g.success_rate])
    return out
