"""Tabular Q-learning with uncertainty (paper eq. 1, 4, 5; SPEC 2), on any finite world.

:class:`QLearner` keeps the agent's tables (Q, U, C and the Welford accumulators of the TD
targets) and runs whole episodes in the numba kernel
:func:`fconcepts._kernels.learning.run_episodes`. The agent sees the world through a percept
table (world state -> its own id).

The learner knows nothing of transfer. A ``transfer`` object (a
:class:`fconcepts.transfer.TransferPolicy`, or anything with the same :class:`Transfer`
protocol) hands it the kernel bundles it runs with: ``transfer.start_run(world, n_ids)``
returns a *run* whose ``bundles()`` are the advice (a source hierarchy and its schedule, SPEC
7), the identification inputs and the run's own identification state. A policy creates a fresh
run (fresh identification state) each time; a run's ``start_run`` returns the run itself, so
passing the run again (``LearningResult.transfer_run``) continues it.

One exploration option belongs to the learner itself: ``QLearner.learn(count_bonus=beta)``
chooses its own actions by softmax over ``Q(s, a) + beta / sqrt(C(s, a) + 1)`` (the
``count-bonus`` control of :mod:`fconcepts.conditions`); the updates stay eq. 1, 4 and 5.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from fconcepts._kernels import bundles as kb
from fconcepts._kernels.learning import run_episodes
from fconcepts._kernels.world import SENSOR_TABLE, WORLD_TABLES
from fconcepts.errors import InputError, require
from fconcepts.seeding import SeedLike, kernel_state
from fconcepts.worlds.base import FiniteWorld


class TransferRun(Protocol):
    """One target run's use of a transfer (what ``Transfer.start_run`` returns)."""

    def start_run(self, world: FiniteWorld, n_ids: int) -> TransferRun: ...

    def bundles(self) -> tuple[kb.Advice, kb.IdentInputs, kb.IdentState]: ...


class Transfer(Protocol):
    """What :meth:`QLearner.learn` needs of its ``transfer`` argument."""

    def start_run(self, world: FiniteWorld, n_ids: int) -> TransferRun: ...

    def initial_q(self) -> np.ndarray: ...


class PastPolicy(Protocol):
    """What :meth:`QLearner.learn` needs of its ``reuse`` argument (e.g.
    :class:`fconcepts.transfer.PolicyReuse`)."""

    policy: np.ndarray
    psi: float
    upsilon: float


TAU_UNITS = ("episode", "step")  # what the temperature's n counts


@dataclass(frozen=True)
class LearnerConfig:
    """Parameters of the learner (SPEC 2). Defaults are the paper's.

    Parameters
    ----------
    alpha : float
        Learning rate in (0, 1] (paper: 0.1).
    gamma : float
        Discount factor in [0, 1] (paper: 0.9).
    K : float
        Scale of the visit count in ``U = var / (K C + 1)`` (eq. 5); non-negative.
    U0 : float
        Uncertainty of a pair with fewer than two targets ("a large positive value").
    tau_scale, tau_decay, tau_min : float
        Temperature schedule ``tau_n = tau_scale * exp(-tau_decay * n) + tau_min``; the
        paper's ``exp(-n) + 1`` is ``(1, 1, 1)``.
    tau_unit : {"episode", "step"}
        What ``n`` counts: the agent's finished episodes (default) or its steps.
    max_steps : int
        Step cap of an episode; cut episodes are counted (SPEC 2).
    """

    alpha: float = 0.1
    gamma: float = 0.9
    K: float = 1.0
    U0: float = 1000.0
    tau_scale: float = 1.0
    tau_decay: float = 1.0
    tau_min: float = 1.0
    tau_unit: str = field(default="episode", metadata={"choices": TAU_UNITS})
    max_steps: int = 1000

    def __post_init__(self) -> None:
        require(0.0 < self.alpha <= 1.0, f"alpha must lie in (0, 1], got {self.alpha}")
        require(0.0 <= self.gamma <= 1.0, f"gamma must lie in [0, 1], got {self.gamma}")
        require(np.isfinite(self.K) and self.K >= 0.0, f"K must be >= 0, got {self.K}")
        require(np.isfinite(self.U0) and self.U0 > 0.0, f"U0 must be > 0, got {self.U0}")
        require(np.isfinite(self.tau_scale) and self.tau_scale >= 0.0,
                f"tau_scale must be >= 0, got {self.tau_scale}")
        require(np.isfinite(self.tau_decay) and self.tau_decay >= 0.0,
                f"tau_decay must be >= 0, got {self.tau_decay}")
        require(np.isfinite(self.tau_min) and self.tau_min >= 0.0,
                f"tau_min must be >= 0, got {self.tau_min}")
        require(self.tau_scale + self.tau_min > 0.0,
                "tau must stay positive: tau_min > 0, or tau_scale > 0 with tau_decay = 0")
        require(self.tau_min > 0.0 or self.tau_decay == 0.0,
                "with tau_min = 0 the temperature decays to 0; set tau_min > 0 (tau not positive)")
        require(self.tau_unit in TAU_UNITS,
                f"tau_unit must be 'episode' or 'step', got {self.tau_unit!r}")
        require(int(self.max_steps) == self.max_steps and self.max_steps >= 1,
                f"max_steps must be an integer >= 1, got {self.max_steps}")

    def to_dict(self) -> dict:
        """The parameters as a plain dict (for configuration files)."""
        return asdict(self)

    def temperature(self, n: int | np.ndarray) -> float | np.ndarray:
        """The softmax temperature after ``n`` episodes (or steps)."""
        return self.tau_scale * np.exp(-self.tau_decay * np.asarray(n, float)) + self.tau_min


@dataclass
class LearningResult:
    """What one call of :meth:`QLearner.learn` produced.

    Attributes
    ----------
    returns : ndarray of shape (n_episodes,)
        Undiscounted sum of rewards of each episode.
    lengths : ndarray of shape (n_episodes,), int64
        Steps of each episode.
    cut : ndarray of shape (n_episodes,), bool
        Whether the episode hit the step cap instead of a terminal state.
    advised : ndarray of shape (n_episodes,), int64
        Steps whose action the hierarchy chose (0 without transfer).
    advised_optimal : ndarray of shape (n_episodes,), int64
        Advised steps whose advised best action is optimal (needs ``optimal``; else 0).
    Q, U : ndarray of shape (n_ids, n_actions)
        The learner's tables after the episodes (copies).
    C : ndarray of shape (n_ids, n_actions), int64
        Visit counts.
    level_advised, level_optimal : ndarray of shape (H + 1,), int64
        Advised steps per hierarchy level (index 1..H; index 0 unused), and how many of them
        advised an optimal best action. Empty (shape (1,)) without transfer.
    outcome_counts : ndarray of shape (n_outcomes,), int64, or None
        With ``record_outcomes``: how often each world outcome was drawn (the agent's own
        experience, from which :class:`fconcepts.identification.SourceModel` is built).
    start_counts : ndarray of shape (n_ids,), int64, or None
        With ``record_outcomes``: how many episodes started in each of the agent's ids (its
        own start-state counts, the start-state prior of the mapping-free identification).
    transfer_run : object or None
        The transfer run these episodes used (``transfer.start_run(...)``); pass it as
        ``transfer`` to a later :meth:`QLearner.learn` to continue its identification state.
    """

    returns: np.ndarray
    lengths: np.ndarray
    cut: np.ndarray
    advised: np.ndarray
    advised_optimal: np.ndarray
    Q: np.ndarray
    U: np.ndarray
    C: np.ndarray
    level_advised: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    level_optimal: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    outcome_counts: np.ndarray | None = None
    start_counts: np.ndarray | None = None
    transfer_run: Any = None

    @property
    def n_cut(self) -> int:
        """Number of episodes cut at the step cap."""
        return int(self.cut.sum())


rng_state = kernel_state  # a seed's xoshiro256** state (fconcepts.seeding owns the streams)


def world_bundle(world: FiniteWorld) -> kb.World:
    """The kernel's :class:`~fconcepts._kernels.bundles.World` of a finite world (its outcome
    tables, ``WORLD_TABLES``, and which outcomes count as success); a world stepped by its
    own kernel gives its bundle itself (``world.stepped_bundle()``, e.g. Mountain Car's)."""
    stepped = getattr(world, "stepped_bundle", None)
    if stepped is not None:
        return stepped()
    return kb.World(WORLD_TABLES, int(world.n_actions), world.offsets, world.prob,
                    world.next_state, world.reward, world.terminal, np.cumsum(world.start),
                    world.success_outcomes)


def sensor_bundle(percept: np.ndarray) -> kb.Sensor:
    """The kernel's :class:`~fconcepts._kernels.bundles.Sensor` of a percept table (world
    state -> id, ``SENSOR_TABLE``)."""
    return kb.Sensor(SENSOR_TABLE, kb.kernel_array(percept, np.int64))


def _as_percept(world: FiniteWorld, percept: np.ndarray | None) -> tuple[np.ndarray, int]:
    if percept is None:
        return np.arange(world.n_states, dtype=np.int64), world.n_states
    p = getattr(percept, "percept", percept)  # a Perception or a plain array
    p = np.asarray(p)
    require(p.shape == (world.n_states,),
            f"percept must map each of the world's {world.n_states} states to an id, "
            f"got shape {p.shape}")
    require(np.issubdtype(p.dtype, np.integer), "percept must hold integer ids")
    require(bool(np.all(p >= 0)), "percept ids must be >= 0")
    return np.ascontiguousarray(p, dtype=np.int64), int(p.max()) + 1


@dataclass
class QLearner:
    """A tabular Q-learner with uncertainty that sees ``world`` through ``percept``.

    Parameters
    ----------
    world : FiniteWorld
        The world it acts in.
    percept : ndarray of shape (n_states,) or Perception, optional
        World state -> the agent's id (default: the world state itself).
    config : LearnerConfig
        Learning parameters.
    q_init : ndarray of shape (n_actions,) or (n_ids, n_actions), optional
        Initial Q (default 0). U starts at ``config.U0`` everywhere, C at 0.
    """

    world: FiniteWorld
    percept: np.ndarray | None = None
    config: LearnerConfig = field(default_factory=LearnerConfig)
    q_init: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._percept, self.n_ids = _as_percept(self.world, self.percept)
        m = self.world.n_actions
        shape = (self.n_ids, m)
        if self.q_init is None:
            self.Q = np.zeros(shape)
        else:
            q0 = np.asarray(self.q_init, dtype=np.float64)
            require(q0.shape in ((m,), shape),
                    f"q_init must have shape ({m},) or {shape}, got {q0.shape}")
            require(bool(np.all(np.isfinite(q0))), "q_init must be finite")
            self.Q = np.array(np.broadcast_to(q0, shape), dtype=np.float64, order="C")
        self.U = np.full(shape, float(self.config.U0))
        self.C = np.zeros(shape, dtype=np.int64)
        self._mean = np.zeros(shape)
        self._m2 = np.zeros(shape)
        self._world = world_bundle(self.world)
        self._sensor = sensor_bundle(self._percept)
        self.episodes_done = 0
        self.steps_done = 0
        self._rng: np.ndarray | None = None

    def variance(self) -> np.ndarray:
        """Sample variance of the TD targets of each pair (NaN with fewer than two)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.C >= 2, self._m2 / np.maximum(self.C - 1, 1), np.nan)

    def learn(self, n_episodes: int, seed: SeedLike = None,
              transfer: Transfer | TransferRun | None = None,
              optimal: np.ndarray | None = None,
              reuse: PastPolicy | None = None,
              record_outcomes: bool = False,
              count_bonus: float = 0.0) -> LearningResult:
        """Run ``n_episodes`` episodes; return their outcomes and the tables after them.

        Wraps :func:`fconcepts._kernels.learning.run_episodes`. ``seed`` seeds the random
        stream on the first call (later calls continue it unless a seed is given again).
        ``transfer`` lets a concept hierarchy choose actions (SPEC 7): a
        :class:`fconcepts.transfer.TransferPolicy` starts a new transfer run (its
        identification state fresh); the run of an earlier call
        (``LearningResult.transfer_run``) continues it. ``optimal`` (n_states, n_actions) bool
        marks the world's optimal actions, to score the advice (diagnostic). ``reuse`` is a
        known-mapping baseline: pi-reuse of a past policy over world states.
        ``record_outcomes`` counts the outcomes drawn (``LearningResult.outcome_counts``) and
        the ids episodes start in (``LearningResult.start_counts``).
        ``count_bonus`` (beta >= 0) adds the visit-count bonus ``beta / sqrt(C(s, a) + 1)`` to
        ``Q(s, a)`` in the learner's own softmax (the ``count-bonus`` control of
        :mod:`fconcepts.conditions`): it only chooses actions; Q, U and C are updated as
        without it, and ``0`` (default) is the paper's learner, bit for bit.
        """
        require(int(n_episodes) == n_episodes and n_episodes >= 1,
                f"n_episodes must be an integer >= 1, got {n_episodes}")
        require(np.isfinite(count_bonus) and count_bonus >= 0.0,
                f"count_bonus must be a finite number >= 0, got {count_bonus}")
        n_episodes = int(n_episodes)
        if seed is not None or self._rng is None:
            self._rng = rng_state(seed)
        cfg, m = self.config, self.world.n_actions
        run = self._transfer_run(transfer)
        if run is None:
            advice, ident = kb.no_advice(m), kb.no_identification(m)
            ident_state = kb.no_identification_state()
        else:
            advice, ident, ident_state = run.bundles()
        out = self._outputs(n_episodes, advice.H, optimal, record_outcomes)
        by_steps = cfg.tau_unit == "step"
        params = kb.LearnParams(
            float(cfg.alpha), float(cfg.gamma), float(cfg.K), float(cfg.U0),
            float(cfg.tau_scale), float(cfg.tau_decay), float(cfg.tau_min), by_steps,
            int(cfg.max_steps), n_episodes,
            int(self.steps_done if by_steps else self.episodes_done), float(count_bonus))
        tables = kb.Tables(self.Q, self.U, self.C, self._mean, self._m2)
        steps = run_episodes(self._world, self._sensor, tables, params, advice, ident,
                             ident_state, self._reuse(reuse), out, self._rng)
        self.episodes_done += n_episodes
        self.steps_done += int(steps)
        if not np.all(np.isfinite(self.Q)):
            raise FloatingPointError(
                "Q became NaN or infinite: the rewards are too large for these alpha/gamma; "
                "rescale the rewards or lower gamma")
        if not (np.all(np.isfinite(self.U)) and np.all(np.isfinite(self._m2))):
            raise FloatingPointError(
                "U became NaN or infinite (the variance of the TD targets overflows): the "
                "rewards are too large; rescale the rewards or lower gamma")
        return LearningResult(out.returns, out.lengths, out.cut, out.advised,
                              out.advised_optimal, Q=self.Q.copy(), U=self.U.copy(),
                              C=self.C.copy(), level_advised=out.level_advised,
                              level_optimal=out.level_optimal,
                              outcome_counts=out.outcome_counts if record_outcomes else None,
                              start_counts=out.start_counts if record_outcomes else None,
                              transfer_run=run)

    def _transfer_run(self, transfer: Transfer | TransferRun | None) -> TransferRun | None:
        """The transfer run of a ``learn`` call (None without transfer)."""
        if transfer is None:
            return None
        if not callable(getattr(transfer, "start_run", None)):
            raise InputError("transfer must be a fconcepts.transfer.TransferPolicy (or the "
                             f"transfer_run of an earlier result), got {type(transfer).__name__}")
        return transfer.start_run(self.world, self.n_ids)

    def _outputs(self, n_episodes: int, H: int, optimal: np.ndarray | None,
                 record_outcomes: bool) -> kb.Outputs:
        """The kernel's output arrays (zeros) and the scoring table ``optimal``, checked."""
        w, m = self.world, self.world.n_actions
        if optimal is None:
            opt = np.zeros((0, m), dtype=np.bool_)
        else:
            opt = np.ascontiguousarray(optimal, dtype=np.bool_)
            require(opt.shape == (w.n_states, m),
                    f"optimal must have shape ({w.n_states}, {m}), got {opt.shape}")
        return kb.Outputs(opt, np.zeros(n_episodes), np.zeros(n_episodes, np.int64),
                          np.zeros(n_episodes, np.bool_), np.zeros(n_episodes, np.int64),
                          np.zeros(n_episodes, np.int64), np.zeros(H + 1, np.int64),
                          np.zeros(H + 1, np.int64),
                          np.zeros(w.n_outcomes if record_outcomes else 0, np.int64),
                          np.zeros(self.n_ids if record_outcomes else 0, np.int64))

    def _reuse(self, reuse: PastPolicy | None) -> kb.Reuse:
        """The kernel's pi-reuse bundle, checked against the world."""
        if reuse is None:
            return kb.no_reuse()
        w, m = self.world, self.world.n_actions
        r_policy = np.ascontiguousarray(reuse.policy, dtype=np.int64)
        require(r_policy.shape == (w.n_states,) and bool(np.all((r_policy >= 0)
                                                                & (r_policy < m))),
                f"reuse policy must give an action in [0, {m}) for each of the world's "
                f"{w.n_states} states")
        return kb.Reuse(r_policy, float(reuse.psi), float(reuse.upsilon))


def learn(world: FiniteWorld, n_episodes: int, *, percept: np.ndarray | None = None,
          config: LearnerConfig | None = None, seed: SeedLike = None,
          transfer: Transfer | None = None,
          q_init: np.ndarray | None = None, record_outcomes: bool = False,
          count_bonus: float = 0.0) -> LearningResult:
    """Learn ``n_episodes`` from scratch on ``world``: a one-call form of :class:`QLearner`.

    With ``transfer`` and no ``q_init``, Q starts from the transfer policy's initial values
    (SPEC 7 step 2: the top concept's action_values). ``record_outcomes`` counts every
    outcome drawn (``outcome_counts``: the agent's own experience, from which
    :meth:`fconcepts.identification.SourceModel.from_outcome_counts` builds its model).
    ``count_bonus``: the visit-count exploration bonus of :meth:`QLearner.learn`.
    """
    if q_init is None and transfer is not None:
        q_init = transfer.initial_q()
    agent = QLearner(world, percept, config or LearnerConfig(), q_init)
    return agent.learn(n_episodes, seed=seed, transfer=transfer,
                       record_outcomes=record_outcomes, count_bonus=count_bonus)
