"""Finite worlds as flat outcome tables (SPEC 1).

A world holds, for every state-action pair ``(s, a)``, a list of outcomes
``(probability, next state, reward, terminal)``. The lists are stored flat, as Gymnasium's ``P``
is read: the outcomes of ``(s, a)`` are entries ``offsets[s * m + a]`` up to
``offsets[s * m + a + 1]`` of ``prob``, ``next_state``, ``reward`` and ``terminal``. A start
distribution over states completes it. The learner's kernel samples from these arrays directly.

Success (issue 13). An episode that ends is not always one that succeeds (a FrozenLake hole
ends it too), so a world may say which of its terminal outcomes reach the goal: ``success``,
one flag per outcome beside ``terminal``, with a one-line ``success_rule`` that the reports
print. It is a flag per *outcome*, not a mask over states, because an outcome is what a world
is made of (SPEC 1): the roll-outs read the flag of the outcome they drew, a rule over the
transition (its reward, as Gymnasium's default rule reads it) needs no state to stand for it,
and a world whose terminal outcomes all enter one sink state can still tell a success from a
failure. A mask of goal states becomes these flags with :meth:`FiniteWorld.with_goal`. A world
without them (``success is None``) keeps the old meaning: any terminal state counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fconcepts.errors import InputError, require

Outcome = tuple[float, int, float, bool]

_PROB_TOL = 1e-9

#: The ``success_rule`` of a world that gives no success predicate (``success is None``).
NO_SUCCESS_RULE = "any terminal state (this world gives no success predicate)"
#: The ``success_rule`` of a predicate given without a description.
UNNAMED_SUCCESS_RULE = "the world's own success predicate (given without a description)"


@dataclass(frozen=True, eq=False)
class FiniteWorld:
    """A finite Markov decision process stored as flat outcome arrays.

    Parameters
    ----------
    n_states, n_actions : int
        Number of world states ``S`` and of actions ``m``.
    offsets : ndarray of shape (S * m + 1,), int64
        Outcomes of ``(s, a)`` are the entries ``offsets[s*m+a]:offsets[s*m+a+1]``.
    prob, reward : ndarray of shape (K,), float64
        Probability and reward of each outcome.
    next_state : ndarray of shape (K,), int64
        Next world state of each outcome.
    terminal : ndarray of shape (K,), bool
        Whether the outcome ends the episode.
    start : ndarray of shape (S,), float64
        Start distribution.
    name : str
        A label used in reports.
    success : ndarray of shape (K,), bool, optional
        Which outcomes count as success (the goal reached): a subset of the terminal ones.
        None: the world gives no success predicate, and any terminal outcome counts
        (:attr:`success_outcomes`).
    success_rule : str
        One line saying what success is, for the reports ("the goal cell reached");
        filled in when empty (:data:`NO_SUCCESS_RULE` without a predicate).
    """

    n_states: int
    n_actions: int
    offsets: np.ndarray
    prob: np.ndarray
    next_state: np.ndarray
    reward: np.ndarray
    terminal: np.ndarray
    start: np.ndarray
    name: str = "world"
    success: np.ndarray | None = None
    success_rule: str = ""

    def __post_init__(self) -> None:
        S, m = int(self.n_states), int(self.n_actions)
        require(S >= 1, f"n_states must be at least 1, got {S}")
        require(m >= 1, f"n_actions must be at least 1, got {m}")
        conv = {
            "offsets": np.int64, "prob": np.float64, "next_state": np.int64,
            "reward": np.float64, "terminal": np.bool_, "start": np.float64,
        }
        for field, dtype in conv.items():
            arr = np.ascontiguousarray(getattr(self, field), dtype=dtype)
            arr.setflags(write=False)
            object.__setattr__(self, field, arr)
        if self.success is not None:
            arr = np.array(self.success)  # a copy: the world owns its flags
            require(arr.dtype == np.bool_, "success must be a bool array, one flag per "
                                           f"outcome (got dtype {arr.dtype}); a mask or list "
                                           "of goal states goes through with_goal")
            arr.setflags(write=False)
            object.__setattr__(self, "success", arr)
        require(isinstance(self.success_rule, str) and "\n" not in self.success_rule,
                f"success_rule must be one line of text, got {self.success_rule!r}")
        if not self.success_rule:
            object.__setattr__(self, "success_rule", NO_SUCCESS_RULE if self.success is None
                               else UNNAMED_SUCCESS_RULE)
        object.__setattr__(self, "n_states", S)
        object.__setattr__(self, "n_actions", m)
        self._validate()

    def _validate(self) -> None:
        S, m = self.n_states, self.n_actions
        off = self.offsets
        require(off.shape == (S * m + 1,),
                f"offsets must have shape ({S * m + 1},) = n_states*n_actions+1, got {off.shape}")
        require(off[0] == 0, "offsets[0] must be 0")
        counts = np.diff(off)
        require(bool(np.all(counts >= 1)),
                "every (state, action) needs at least one outcome; "
                f"(s, a) = {divmod(int(np.argmin(counts)), m)} has none")
        K = int(off[-1])
        for field in ("prob", "next_state", "reward", "terminal"):
            arr = getattr(self, field)
            require(arr.shape == (K,), f"{field} must have shape ({K},) to match offsets[-1], "
                                       f"got {arr.shape}")
        require(bool(np.all(np.isfinite(self.prob))) and bool(np.all(self.prob >= 0)),
                "outcome probabilities must be finite and non-negative")
        require(bool(np.all(np.isfinite(self.reward))), "rewards must be finite (no NaN or inf)")
        require(bool(np.all((self.next_state >= 0) & (self.next_state < S))),
                f"next_state ids must lie in [0, {S})")
        sums = np.add.reduceat(self.prob, off[:-1])
        bad = np.flatnonzero(np.abs(sums - 1.0) > _PROB_TOL)
        require(bad.size == 0, "outcome probabilities of each (s, a) must sum to 1; "
                f"(s, a) = {divmod(int(bad[0]), m) if bad.size else None} sums to "
                f"{sums[bad[0]] if bad.size else None}")
        if self.success is not None:
            require(self.success.shape == (K,), f"success must have shape ({K},), one flag per "
                                                f"outcome, got {self.success.shape}")
            bad = np.flatnonzero(self.success & ~self.terminal)
            require(bad.size == 0, "success must flag terminal outcomes only (an episode "
                    f"succeeds as it ends); outcome {bad[0] if bad.size else None} is not "
                    "terminal")
        require(self.start.shape == (S,), f"start must have shape ({S},), got {self.start.shape}")
        require(bool(np.all(np.isfinite(self.start))) and bool(np.all(self.start >= 0))
                and abs(float(self.start.sum()) - 1.0) <= 1e-9,
                "start must be a probability distribution over states (non-negative, sum 1)")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_outcomes(
        cls,
        outcomes: Sequence[Sequence[Sequence[Outcome]]],
        start: np.ndarray | Sequence[float],
        name: str = "world",
    ) -> FiniteWorld:
        """Build from nested lists ``outcomes[s][a] = [(p, s', r, terminal), ...]``."""
        S = len(outcomes)
        require(S >= 1, "outcomes must list at least one state")
        m = len(outcomes[0])
        offsets = [0]
        flat: list[Outcome] = []
        for s, row in enumerate(outcomes):
            require(len(row) == m, f"state {s} lists {len(row)} actions, state 0 lists {m}")
            for a, outs in enumerate(row):
                require(len(outs) >= 1, f"(s, a) = ({s}, {a}) has no outcome")
                for o in outs:
                    require(len(o) == 4, f"(s, a) = ({s}, {a}): an outcome must be "
                                         f"(probability, next_state, reward, terminal), got {o!r}")
                    flat.append((float(o[0]), int(o[1]), float(o[2]), bool(o[3])))
                offsets.append(len(flat))
        arr = np.array(flat, dtype=object).reshape(-1, 4) if flat else np.zeros((0, 4))
        return cls(S, m, np.array(offsets), arr[:, 0].astype(float), arr[:, 1].astype(np.int64),
                   arr[:, 2].astype(float), arr[:, 3].astype(bool), np.asarray(start, float),
                   name)

    @classmethod
    def from_deterministic(
        cls,
        next_state: np.ndarray,
        reward: np.ndarray,
        terminal: np.ndarray,
        start: np.ndarray,
        noise: float = 0.0,
        name: str = "world",
    ) -> FiniteWorld:
        """Build from deterministic tables of shape (S, m) plus action noise (SPEC 1).

        With probability ``noise`` the executed action is drawn uniformly from the *other*
        ``m - 1`` actions: outcome ``b`` of ``(s, a)`` has probability ``1 - noise`` if
        ``b == a`` and ``noise / (m - 1)`` otherwise. Outcomes with probability 0 are left out.
        """
        ns = np.asarray(next_state, dtype=np.int64)
        rw = np.asarray(reward, dtype=np.float64)
        te = np.asarray(terminal, dtype=bool)
        require(ns.ndim == 2, f"next_state must have shape (S, m), got {ns.shape}")
        require(rw.shape == ns.shape and te.shape == ns.shape,
                f"reward and terminal must have the shape of next_state {ns.shape}, "
                f"got {rw.shape} and {te.shape}")
        noise = float(noise)
        require(0.0 <= noise < 1.0, f"noise must lie in [0, 1), got {noise}")
        S, m = ns.shape
        require(noise == 0.0 or m >= 2, "action noise needs at least two actions")
        if noise == 0.0:
            probs = np.eye(m)
        else:
            probs = np.full((m, m), noise / (m - 1))
            np.fill_diagonal(probs, 1.0 - noise)
        keep = probs > 0  # keep[a, b]: executed action b is an outcome of chosen action a
        per_sa = keep.sum(axis=1)
        offsets = np.concatenate([[0], np.cumsum(np.tile(per_sa, S))])
        a_idx, b_idx = np.nonzero(keep)  # row-major: grouped by chosen action a
        s_rep = np.repeat(np.arange(S), a_idx.size)
        b_rep = np.tile(b_idx, S)
        p_rep = np.tile(probs[a_idx, b_idx], S)
        return cls(S, m, offsets, p_rep, ns[s_rep, b_rep], rw[s_rep, b_rep], te[s_rep, b_rep],
                   np.asarray(start, float), name)

    @classmethod
    def from_gymnasium(cls, env, name: str | None = None, n_resets: int = 2000,
                       seed: int = 0, success: str = "largest-reward") -> FiniteWorld:
        """Build from a Gymnasium env with a ``P`` table (Taxi-v4, FrozenLake-v1, ...); its
        success predicate by Gymnasium's default rule (a terminal transition with the largest
        terminal reward) unless ``success="terminal"``.

        See :func:`fconcepts.worlds.gym_bridge.world_from_gymnasium`.
        """
        from fconcepts.worlds.gym_bridge import world_from_gymnasium

        return world_from_gymnasium(env, name=name, n_resets=n_resets, seed=seed,
                                    success=success)

    def relabelled(self, states: np.ndarray | Sequence[int]) -> FiniteWorld:
        """The same world with its states renumbered: old state ``s`` is ``states[s]``.

        Every ``(s, a)`` keeps its outcome list in its order, so one uniform number draws the
        same outcome; only the start draw (over the renumbered start distribution) differs.
        Perceptions follow with :meth:`fconcepts.perception.Perception.relabelled`.
        """
        from fconcepts.perception import check_permutation

        perm = check_permutation(states, self.n_states, "states")
        m = self.n_actions
        inv = np.argsort(perm)  # new state -> old state
        counts = np.diff(self.offsets).reshape(self.n_states, m)
        lo = self.offsets[:-1].reshape(self.n_states, m)
        take = np.concatenate([np.arange(lo[s, a], lo[s, a] + counts[s, a])
                               for s in inv for a in range(m)])
        offsets = np.concatenate([[0], np.cumsum(counts[inv].reshape(-1))])
        success = None if self.success is None else self.success[take]
        return FiniteWorld(self.n_states, m, offsets, self.prob[take], perm[self.next_state[take]],
                           self.reward[take], self.terminal[take], self.start[inv], self.name,
                           success, self.success_rule)

    # ------------------------------------------------------------------ success
    def with_success(self, success: np.ndarray | Sequence[bool] | None,
                     rule: str = "") -> FiniteWorld:
        """A copy whose success predicate is ``success``, one flag per outcome.

        Parameters
        ----------
        success : ndarray of shape (K,), bool, or None
            The outcomes that count as success, terminal ones only; None: no predicate (any
            terminal outcome counts).
        rule : str
            Its one-line description for the reports (empty: a generic one).
        """
        return FiniteWorld(self.n_states, self.n_actions, self.offsets, self.prob,
                           self.next_state, self.reward, self.terminal, self.start, self.name,
                           None if success is None else np.asarray(success), rule)

    def with_goal(self, goal: np.ndarray | Sequence[int] | Sequence[bool],
                  rule: str = "") -> FiniteWorld:
        """A copy in which a terminal outcome succeeds when it enters a goal state.

        Parameters
        ----------
        goal : ndarray of shape (S,), bool, or sequence of int
            A mask over world states, or the goal states' ids.
        rule : str
            Its one-line description for the reports ("the goal cell reached").
        """
        goal = np.asarray(goal)
        if goal.dtype == np.bool_:
            require(goal.shape == (self.n_states,),
                    f"a goal mask must have shape ({self.n_states},), got {goal.shape}")
            mask = goal
        else:
            require(goal.ndim == 1 and (goal.size == 0 or np.issubdtype(goal.dtype, np.integer)),
                    "goal must be a bool mask over world states or a list of state ids")
            require(bool(np.all((goal >= 0) & (goal < self.n_states))),
                    f"goal states must lie in [0, {self.n_states})")
            mask = np.zeros(self.n_states, bool)
            mask[goal] = True
        return self.with_success(self.terminal & mask[self.next_state], rule)

    @property
    def success_outcomes(self) -> np.ndarray:
        """The outcomes that count as success, shape (K,) bool: ``success``, or ``terminal``
        when the world gives no predicate (what the kernels' roll-outs read)."""
        return self.terminal if self.success is None else self.success

    def success_states(self) -> np.ndarray:
        """The world states a successful episode ends in (the next states of the success
        outcomes), sorted."""
        return np.unique(self.next_state[self.success_outcomes])

    # ------------------------------------------------------------------ views
    @property
    def n_outcomes(self) -> int:
        """Total number of stored outcomes ``K``."""
        return int(self.offsets[-1])

    def outcomes(self, s: int, a: int) -> list[Outcome]:
        """The outcome list of ``(s, a)`` as ``(p, s', r, terminal)`` tuples."""
        if not (0 <= s < self.n_states and 0 <= a < self.n_actions):
            raise InputError(f"(s, a) = ({s}, {a}) out of range "
                             f"[0, {self.n_states}) x [0, {self.n_actions})")
        i = s * self.n_actions + a
        lo, hi = int(self.offsets[i]), int(self.offsets[i + 1])
        return [(float(self.prob[k]), int(self.next_state[k]), float(self.reward[k]),
                 bool(self.terminal[k])) for k in range(lo, hi)]

    def expected_reward(self) -> np.ndarray:
        """Expected immediate reward of each ``(s, a)``, shape (S, m)."""
        r = np.add.reduceat(self.prob * self.reward, self.offsets[:-1])
        return r.reshape(self.n_states, self.n_actions)

    def value_iteration(self, gamma: float, tol: float = 1e-12,
                        max_iter: int = 100_000) -> np.ndarray:
        """Optimal action values ``Q*`` of shape (S, m) by value iteration (discount ``gamma``)."""
        require(0.0 <= gamma < 1.0, f"value iteration needs gamma in [0, 1), got {gamma}")
        S, m = self.n_states, self.n_actions
        seg = np.repeat(np.arange(S * m), np.diff(self.offsets))
        cont = np.where(self.terminal, 0.0, 1.0)
        q = np.zeros(S * m)
        for _ in range(max_iter):
            v = q.reshape(S, m).max(axis=1)
            tgt = self.prob * (self.reward + gamma * cont * v[self.next_state])
            new = np.bincount(seg, weights=tgt, minlength=S * m)
            if np.max(np.abs(new - q)) < tol:
                q = new
                break
            q = new
        return q.reshape(S, m)
