"""Tabular Q-learning with uncertainty (paper eq. 1, 4, 5; SPEC 2), on any finite world.

:class:`QLearner` keeps the agent's tables (Q, U, C and the Welford accumulators of the TD
targets) and runs whole episodes in the numba kernel
:func:`fconcepts._kernels.learning.run_episodes`. The agent sees the world through a percept
table (world state -> its own id); with a :class:`fconcepts.transfer.TransferPolicy` the same
kernel chooses actions from a source agent's concept hierarchy during the first visits of each
state (SPEC 7).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from fconcepts._kernels.identification import IDENT_LOCALISE
from fconcepts._kernels.learning import run_episodes
from fconcepts.errors import InputError, require
from fconcepts.worlds.base import FiniteWorld

if TYPE_CHECKING:
    from fconcepts.transfer import PolicyReuse, TransferPolicy

SeedLike = int | np.random.SeedSequence | None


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
    tau_unit: str = "episode"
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
        require(self.tau_unit in ("episode", "step"),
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

    @property
    def n_cut(self) -> int:
        """Number of episodes cut at the step cap."""
        return int(self.cut.sum())


def rng_state(seed: SeedLike) -> np.ndarray:
    """A fresh xoshiro256** state (uint64[4]) from a seed or ``SeedSequence``."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    state = ss.generate_state(4, dtype=np.uint64)
    if not state.any():  # the all-zero state is the one xoshiro cannot leave
        state[0] = 1
    return state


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
            self.Q = np.array(np.broadcast_to(q0, shape), dtype=np.float64)
        self.U = np.full(shape, float(self.config.U0))
        self.C = np.zeros(shape, dtype=np.int64)
        self._mean = np.zeros(shape)
        self._m2 = np.zeros(shape)
        self._start_cdf = np.cumsum(self.world.start)
        self.episodes_done = 0
        self.steps_done = 0
        self._rng: np.ndarray | None = None
        # the target's own identification state (issue 7), kept across learn() calls
        self._rsum = np.zeros(shape)
        self._rsq = np.zeros(shape)
        self._belief = np.zeros((0, 0))  # soft counts (n_ids, X) of the localisation filter
        self._belief_tot = np.zeros(0)

    def variance(self) -> np.ndarray:
        """Sample variance of the TD targets of each pair (NaN with fewer than two)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.C >= 2, self._m2 / np.maximum(self.C - 1, 1), np.nan)

    def learn(self, n_episodes: int, seed: SeedLike = None,
              transfer: TransferPolicy | None = None,
              optimal: np.ndarray | None = None,
              reuse: PolicyReuse | None = None,
              record_outcomes: bool = False) -> LearningResult:
        """Run ``n_episodes`` episodes; return their outcomes and the tables after them.

        Wraps :func:`fconcepts._kernels.learning.run_episodes`. ``seed`` seeds the random
        stream on the first call (later calls continue it unless a seed is given again).
        ``transfer`` lets a concept hierarchy choose actions (SPEC 7). ``optimal`` (n_states,
        n_actions) bool marks the world's optimal actions, to score the advice (diagnostic).
        ``reuse`` is a known-mapping baseline: pi-reuse of a past policy over world states.
        ``record_outcomes`` counts the outcomes drawn (``LearningResult.outcome_counts``).
        """
        require(int(n_episodes) == n_episodes and n_episodes >= 1,
                f"n_episodes must be an integer >= 1, got {n_episodes}")
        n_episodes = int(n_episodes)
        if seed is not None or self._rng is None:
            self._rng = rng_state(seed)
        w, cfg, m = self.world, self.config, self.world.n_actions
        from fconcepts.transfer import TransferPolicy, kernel_arrays

        if transfer is not None and not isinstance(transfer, TransferPolicy):
            raise InputError("transfer must be a fconcepts.transfer.TransferPolicy")
        t = kernel_arrays(transfer, w, m)
        if optimal is None:
            opt = np.zeros((0, m), dtype=np.bool_)
        else:
            opt = np.ascontiguousarray(optimal, dtype=np.bool_)
            require(opt.shape == (w.n_states, m),
                    f"optimal must have shape ({w.n_states}, {m}), got {opt.shape}")
        out = (np.zeros(n_episodes), np.zeros(n_episodes, np.int64),
               np.zeros(n_episodes, np.bool_), np.zeros(n_episodes, np.int64),
               np.zeros(n_episodes, np.int64))
        per_level = (np.zeros(t.H + 1, np.int64), np.zeros(t.H + 1, np.int64))
        if reuse is None:
            r_policy, psi0, upsilon = np.zeros(0, np.int64), 0.0, 1.0
        else:
            r_policy = np.ascontiguousarray(reuse.policy, dtype=np.int64)
            require(r_policy.shape == (w.n_states,) and bool(np.all((r_policy >= 0)
                                                                    & (r_policy < m))),
                    f"reuse policy must give an action in [0, {m}) for each of the world's "
                    f"{w.n_states} states")
            psi0, upsilon = float(reuse.psi), float(reuse.upsilon)
        by_steps = cfg.tau_unit == "step"
        n_x = t.prior.shape[0]
        if t.ident_mode == IDENT_LOCALISE and self._belief.shape != (self.n_ids, n_x):
            self._belief, self._belief_tot = np.zeros((self.n_ids, n_x)), np.zeros(self.n_ids)
        loc = t.ident_mode == IDENT_LOCALISE
        belief = self._belief if loc else np.zeros((0, 0))
        belief_tot = self._belief_tot if loc else np.zeros(0)
        counts = np.zeros(w.n_outcomes if record_outcomes else 0, np.int64)
        steps = run_episodes(
            w.offsets, w.prob, w.next_state, w.reward, w.terminal, self._start_cdf, self._percept,
            self.Q, self.U, self.C, self._mean, self._m2, self._rng,
            float(cfg.alpha), float(cfg.gamma), float(cfg.K), float(cfg.U0),
            float(cfg.tau_scale), float(cfg.tau_decay), float(cfg.tau_min), by_steps,
            self.steps_done if by_steps else self.episodes_done,
            n_episodes, int(cfg.max_steps),
            t.H, t.center_q, t.center_w, t.action_values, t.level_offsets, t.top, t.tau,
            t.level_mode, t.query_mode, t.query_q, t.query_u, opt, r_policy, psi0, upsilon,
            t.ident_mode, t.ident_par, t.sig_level, t.sig_mean, t.sig_var, t.sig_logprior,
            self._rsum, self._rsq, t.mod_off, t.mod_p, t.mod_next, t.mod_r, t.src_q, t.prior,
            belief, belief_tot, *out, *per_level, counts)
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
        return LearningResult(*out, Q=self.Q.copy(), U=self.U.copy(), C=self.C.copy(),
                              level_advised=per_level[0], level_optimal=per_level[1],
                              outcome_counts=counts if record_outcomes else None)


def learn(world: FiniteWorld, n_episodes: int, *, percept: np.ndarray | None = None,
          config: LearnerConfig | None = None, seed: SeedLike = None,
          transfer: TransferPolicy | None = None,
          q_init: np.ndarray | None = None, record_outcomes: bool = False) -> LearningResult:
    """Learn ``n_episodes`` from scratch on ``world``: a one-call form of :class:`QLearner`.

    With ``transfer`` and no ``q_init``, Q starts from the transfer policy's initial values
    (SPEC 7 step 2: the top concept's action_values). ``record_outcomes`` counts every
    outcome drawn (``outcome_counts``: the agent's own experience, from which
    :meth:`fconcepts.identification.SourceModel.from_outcome_counts` builds its model).
    """
    if q_init is None and transfer is not None:
        q_init = transfer.initial_q()
    agent = QLearner(world, percept, config or LearnerConfig(), q_init)
    return agent.learn(n_episodes, seed=seed, transfer=transfer,
                       record_outcomes=record_outcomes)
