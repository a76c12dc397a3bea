"""Transfer through a concept hierarchy (paper section 6; SPEC 7).

A :class:`TransferPolicy` holds a source agent's hierarchy as flat arrays and tells the learner's
kernel how to use it: in a state whose most-tried action has been tried ``M < H`` times, the
concept of level ``H - M`` nearest to the target's own functional point of that state chooses the
action (softmax over its ``action_values``); afterwards the target's own Q does. The target's Q
starts at the top concept's ``action_values`` (step 2). The concepts only choose actions; the
Q-learning update is unchanged, so convergence is kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fconcepts._kernels.identification import (
    HANDOVER_EXPLORE,
    HANDOVER_OFF,
    HANDOVER_SEED,
    HANDOVER_UNTRIED,
    IDENT_LOCALISE,
    IDENT_NONE,
    N_PAR,
    P_ADVISE,
    P_FADE,
    P_HANDOVER,
)
from fconcepts._kernels.learning import LEVEL_FLAT, LEVEL_PAPER, QUERY_GIVEN, QUERY_OWN
from fconcepts.errors import require
from fconcepts.worlds.base import FiniteWorld

_LEVEL_MODES = {"hierarchy": LEVEL_PAPER, "flat": LEVEL_FLAT}
HANDOVER_MODES = {"off": HANDOVER_OFF, "seed": HANDOVER_SEED, "explore": HANDOVER_EXPLORE,
                  "untried": HANDOVER_UNTRIED}


class _KernelTransfer(NamedTuple):
    H: int
    center_q: np.ndarray
    center_w: np.ndarray  # 1 / (center_u + 1): the kernel's form of eq. 15
    action_values: np.ndarray
    level_offsets: np.ndarray
    top: int
    tau: float
    level_mode: int
    query_mode: int
    query_q: np.ndarray
    query_u: np.ndarray
    # identification (issue 7): all indexed by concept rows or the source's own ids
    ident_mode: int
    ident_par: np.ndarray
    sig_level: int
    sig_mean: np.ndarray
    sig_var: np.ndarray
    sig_logprior: np.ndarray
    mod_off: np.ndarray
    mod_p: np.ndarray
    mod_next: np.ndarray
    mod_r: np.ndarray
    src_q: np.ndarray
    prior: np.ndarray


@dataclass(frozen=True, eq=False)
class TransferPolicy:
    """How a target agent uses a source hierarchy (SPEC 7).

    Parameters
    ----------
    hierarchy : Hierarchy or HierarchyArrays
        The source's concepts; anything with ``to_arrays()`` or the arrays themselves.
    tau : float, optional
        A separate softmax temperature for the advised choices (default: the learner's own).
    levels : {"hierarchy", "flat"}
        ``"hierarchy"``: level ``H - M`` (the paper); ``"flat"``: level 1 while ``M < H``.
    query_points : tuple of two ndarrays of shape (n_world_states, n_actions), optional
        Diagnostic only (``oracle-query``): look concepts up with these points of the *world*
        state instead of the target's own point. It needs the true state mapping.
    init : {"top", "zero"}
        The target's initial Q: the top concept's action_values (the paper) or 0.
    identification : fconcepts.identification.Identification, optional
        A mapping-free way of identifying the advising concept or source state from the
        target's own experience (issue 7); None: the paper's lookup.
    handover : {"off", "seed", "explore", "untried"}
        What happens to Q(s) when the advice of s ends (M reaches H): nothing (the paper's
        "concepts only choose actions"); ``"seed"``: Q(s) takes the advised values (in the
        source's units); ``"explore"``: the actions never tried in s take the best tried
        value, so that the learner's own softmax tries them next; ``"untried"``: only the
        untried actions take their advised values. ``True`` / ``False`` mean ``"seed"`` /
        ``"off"``.
    advise_visits : int, optional
        Advise a state while its most-tried action has fewer than this many visits, instead
        of the paper's H (the number of levels). Beyond H it needs an identification that
        does not pick a level (``localisation``).
    fade : bool
        Take the advice of a state visited M times only with probability ``1 - M / n`` (n the
        advice length), else the learner's own softmax: the advice fades out with the visits
        instead of stopping at once, so that the target's own exploration starts at once.
    """

    hierarchy: object
    tau: float | None = None
    levels: str = "hierarchy"
    query_points: tuple[np.ndarray, np.ndarray] | None = None
    init: str = "top"
    identification: object | None = None
    handover: str | bool = "off"
    advise_visits: int | None = None
    fade: bool = False

    def __post_init__(self) -> None:
        arrays = self.hierarchy.to_arrays() if hasattr(self.hierarchy, "to_arrays") \
            else self.hierarchy
        object.__setattr__(self, "_arrays", arrays)
        require(self.levels in _LEVEL_MODES,
                f"levels must be one of {sorted(_LEVEL_MODES)}, got {self.levels!r}")
        require(self.init in ("top", "zero"), f"init must be 'top' or 'zero', got {self.init!r}")
        require(self.tau is None or (np.isfinite(self.tau) and self.tau > 0),
                f"transfer tau must be positive, got {self.tau}")
        require(len(arrays.level_offsets) >= 2, "the hierarchy has no level")
        if isinstance(self.handover, bool):
            object.__setattr__(self, "handover", "seed" if self.handover else "off")
        require(self.handover in HANDOVER_MODES,
                f"handover must be one of {sorted(HANDOVER_MODES)}, got {self.handover!r}")
        if self.advise_visits is not None:
            n, H = self.advise_visits, len(arrays.level_offsets) - 1
            require(isinstance(n, (int, np.integer)) and n >= 1,
                    f"advise_visits must be a positive integer, got {n!r}")
            localise = getattr(self.identification, "mode", IDENT_NONE) == IDENT_LOCALISE
            require(n <= H or localise, f"advise_visits {n} exceeds the hierarchy's {H} levels; "
                    "only localisation can advise beyond them")

    @property
    def arrays(self):
        """The hierarchy as flat arrays (``HierarchyArrays``)."""
        return self._arrays

    @property
    def n_levels(self) -> int:
        """H, the number of levels."""
        return len(self._arrays.level_offsets) - 1

    @property
    def n_actions(self) -> int:
        """Number of actions of the hierarchy's points."""
        return int(self._arrays.center_q.shape[1])

    def initial_q(self) -> np.ndarray:
        """The target's initial Q row (SPEC 7 step 2), shape (n_actions,)."""
        if self.init == "zero":
            return np.zeros(self.n_actions)
        return np.array(self._arrays.action_values[self._arrays.top], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PolicyReuse:
    """Probabilistic policy reuse (Fernandez and Veloso, 2006), a known-mapping baseline.

    In every episode the agent follows ``policy`` (one action per *world* state: it needs the
    true state mapping) with probability ``psi``, which starts at ``psi`` and is multiplied by
    ``upsilon`` after every step; otherwise it uses its own softmax (the original uses
    epsilon-greedy; here the learner's exploration is kept so that only the reuse differs).

    Parameters
    ----------
    policy : ndarray of shape (n_world_states,), int
        The past policy's action in each world state.
    psi : float
        Reuse probability at the start of an episode, in [0, 1].
    upsilon : float
        Decay of psi per step, in [0, 1].
    """

    policy: np.ndarray
    psi: float = 1.0
    upsilon: float = 0.95

    def __post_init__(self) -> None:
        require(0.0 <= self.psi <= 1.0, f"psi must lie in [0, 1], got {self.psi}")
        require(0.0 <= self.upsilon <= 1.0, f"upsilon must lie in [0, 1], got {self.upsilon}")


def _schedule_params(policy: TransferPolicy, par: np.ndarray) -> np.ndarray:
    """Write the policy's schedule options (hand-over, advice length, fading) into the
    kernel's parameter vector ``par``, in place; returns it."""
    par[P_HANDOVER] = HANDOVER_MODES[policy.handover]
    par[P_ADVISE] = policy.advise_visits or 0
    par[P_FADE] = float(policy.fade)
    return par


def _ident_arrays(policy: TransferPolicy | None, n_actions: int) -> tuple:
    """The identification inputs of the kernel (empty when off)."""
    e1, e2 = np.zeros(0), np.zeros((0, n_actions))
    ident = None if policy is None else policy.identification
    if ident is None:
        par = np.zeros(N_PAR)
        if policy is not None:
            _schedule_params(policy, par)
        return (IDENT_NONE, par, 1, e2, e2, e1, np.zeros(1, np.int64), e1,
                np.zeros(0, np.int64), e1, e2, e1)
    f = np.ascontiguousarray
    sig = [f(a, dtype=np.float64) if a is not None else e for a, e in
           ((ident.sig_mean, e2), (ident.sig_var, e2), (ident.sig_logprior, e1))]
    if ident.mode == IDENT_LOCALISE:
        mod = ident.model
        require(mod.n_actions == n_actions, "the source model has another number of actions")
        loc = (f(mod.off, dtype=np.int64), f(mod.p, dtype=np.float64),
               f(mod.next, dtype=np.int64), f(mod.r, dtype=np.float64),
               f(ident.src_q, dtype=np.float64), f(ident.prior, dtype=np.float64))
    else:
        loc = (np.zeros(1, np.int64), e1, np.zeros(0, np.int64), e1, e2, e1)
    par = _schedule_params(policy, ident.params())
    return (int(ident.mode), par, int(ident.sig_level), *sig, *loc)


def kernel_arrays(policy: TransferPolicy | None, world: FiniteWorld,
                  n_actions: int) -> _KernelTransfer:
    """The kernel's transfer arguments; ``H = 0`` (no transfer) when ``policy`` is None."""
    empty = np.zeros((0, n_actions))
    if policy is None:
        return _KernelTransfer(0, empty, empty, empty, np.zeros(1, np.int64), 0, 0.0,
                               LEVEL_PAPER, QUERY_OWN, empty, empty,
                               *_ident_arrays(None, n_actions))
    a = policy.arrays
    require(policy.n_actions == n_actions,
            f"the hierarchy has {policy.n_actions} actions, the world {n_actions}: a concept "
            "file must come from a source agent with the world's actions")
    qq, qu, mode = empty, empty, QUERY_OWN
    if policy.query_points is not None:
        qq, qu = (np.ascontiguousarray(x, dtype=np.float64) for x in policy.query_points)
        require(qq.shape == (world.n_states, n_actions) and qu.shape == qq.shape,
                f"query_points must both have shape ({world.n_states}, {n_actions})")
        mode = QUERY_GIVEN
    return _KernelTransfer(
        policy.n_levels,
        np.ascontiguousarray(a.center_q, dtype=np.float64),
        1.0 / (np.asarray(a.center_u, dtype=np.float64) + 1.0),
        np.ascontiguousarray(a.action_values, dtype=np.float64),
        np.ascontiguousarray(a.level_offsets, dtype=np.int64),
        int(a.top), float(policy.tau or 0.0), _LEVEL_MODES[policy.levels], mode, qq, qu,
        *_ident_arrays(policy, n_actions))
