"""Transfer through a concept hierarchy (paper section 6; SPEC 7).

A :class:`TransferPolicy` holds a source agent's hierarchy as flat arrays and tells the learner's
kernel how to use it: in a state whose most-tried action has been tried ``M < H`` times, the
concept of level ``H - M`` nearest to the target's own functional point of that state chooses the
action (softmax over its ``action_values``); afterwards the target's own Q does. The target's Q
starts at the top concept's ``action_values`` (step 2). The concepts only choose actions; the
Q-learning update is unchanged, so convergence is kept.

The learner knows nothing of this module: for each target run it calls
:meth:`TransferPolicy.start_run`, whose :class:`TransferRun` hands the kernel its
:class:`fconcepts._kernels.bundles.Advice` bundle, the identification inputs and the run's own
identification state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fconcepts._kernels import bundles as kb
from fconcepts._kernels.advice import (
    HANDOVER_EXPLORE,
    HANDOVER_OFF,
    HANDOVER_SEED,
    HANDOVER_UNTRIED,
    LEVEL_FLAT,
    LEVEL_PAPER,
    PAD,
    QUERY_GIVEN,
    QUERY_OWN,
)
from fconcepts._kernels.identification import IDENT_LOCALISE, IDENT_NONE
from fconcepts.errors import require
from fconcepts.worlds.base import FiniteWorld

_LEVEL_MODES = {"hierarchy": LEVEL_PAPER, "flat": LEVEL_FLAT}
HANDOVER_MODES = {"off": HANDOVER_OFF, "seed": HANDOVER_SEED, "explore": HANDOVER_EXPLORE,
                  "untried": HANDOVER_UNTRIED}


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

    def start_run(self, world: FiniteWorld, n_ids: int) -> TransferRun:
        """A new target run of this policy in ``world`` with ``n_ids`` target ids: its kernel
        bundles, and an identification state of its own (fresh; never shared by runs).

        :meth:`fconcepts.learning.QLearner.learn` calls it; pass the run it returns
        (``LearningResult.transfer_run``) to a later call to continue the run.
        """
        m = world.n_actions
        ident = self.identification
        if ident is None:
            inputs, state = kb.no_identification(m), kb.no_identification_state()
        else:
            inputs, state = ident.kernel_bundle(m), ident.start_state(n_ids, m)
        return TransferRun(self, self.advice_bundle(world), inputs, state, int(n_ids),
                           world.n_states)

    def advice_bundle(self, world: FiniteWorld) -> kb.Advice:
        """The kernel's :class:`~fconcepts._kernels.bundles.Advice`: the hierarchy and the
        schedule (levels, query points, advice length, fading, hand-over) in ``world``."""
        a, m = self.arrays, world.n_actions
        require(self.n_actions == m,
                f"the hierarchy has {self.n_actions} actions, the world {m}: a concept "
                "file must come from a source agent with the world's actions")
        qq = qu = np.zeros((0, m))
        mode = QUERY_OWN
        if self.query_points is not None:
            qq, qu = (np.ascontiguousarray(x, dtype=np.float64) for x in self.query_points)
            require(qq.shape == (world.n_states, m) and qu.shape == qq.shape,
                    f"query_points must both have shape ({world.n_states}, {m})")
            mode = QUERY_GIVEN
        return kb.Advice(
            self.n_levels,
            *concept_blocks(a.center_q, a.center_u, a.level_offsets),
            np.ascontiguousarray(a.action_values, dtype=np.float64),
            np.ascontiguousarray(a.level_offsets, dtype=np.int64),
            int(a.top), float(self.tau or 0.0), _LEVEL_MODES[self.levels], mode, qq, qu,
            int(self.advise_visits or self.n_levels), bool(self.fade),
            HANDOVER_MODES[self.handover])


def concept_blocks(center_q: np.ndarray, center_u: np.ndarray,
                   level_offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The concepts as the paper's lookup reads them (``Advice.centers``, ``block_offsets``).

    One block per level, contiguous: the centres of the level's concepts, one row per action,
    then their weights ``1 / (U + 1)`` (eq. 15's form), each row the level's number of
    concepts rounded up to a multiple of :data:`PAD` long (the padding, centre 0 and weight 1,
    is summed by the lookup's vector loops, never compared).

    Parameters
    ----------
    center_q, center_u : ndarray of shape (n_concepts, m)
        The eq. 11 centres and eq. 12 uncertainties, level after level.
    level_offsets : ndarray of shape (H + 1,)
        Level l's concepts are rows ``level_offsets[l - 1]:level_offsets[l]``.

    Returns
    -------
    centers : ndarray of shape (sum over levels of 2 m p_l,), float64
    block_offsets : ndarray of shape (H + 1,), int64
    """
    cq = np.asarray(center_q, dtype=np.float64)
    cw = 1.0 / (np.asarray(center_u, dtype=np.float64) + 1.0)
    off = np.asarray(level_offsets, dtype=np.int64)
    m = cq.shape[1]
    sizes = np.diff(off)
    widths = (sizes + PAD - 1) // PAD * PAD
    blocks = np.concatenate([[0], np.cumsum(2 * m * widths)]).astype(np.int64)
    centers = np.empty(int(blocks[-1]))
    for lv, (n, p) in enumerate(zip(sizes, widths, strict=True)):
        block = np.zeros((2 * m, p))
        block[m:] = 1.0
        block[:m, :n] = cq[off[lv]:off[lv + 1]].T
        block[m:, :n] = cw[off[lv]:off[lv + 1]].T
        centers[blocks[lv]:blocks[lv + 1]] = block.ravel()
    return centers, blocks


@dataclass(eq=False)
class TransferRun:
    """One target run of a :class:`TransferPolicy` (made by :meth:`TransferPolicy.start_run`).

    It holds the kernel bundles the learner runs with and the run's own identification state
    (``state``: the target's reward sums and the localisation filter's soft counts, updated
    in place by the kernel), so that the policy and its identification, shared by all runs of
    a case, hold no per-run state. Passing the run again to
    :meth:`fconcepts.learning.QLearner.learn` continues it.
    """

    policy: TransferPolicy
    advice: kb.Advice
    ident: kb.IdentInputs
    state: kb.IdentState
    n_ids: int
    n_world_states: int

    def start_run(self, world: FiniteWorld, n_ids: int) -> TransferRun:
        """This run itself, continued (checked to be of the same world and target ids)."""
        m = self.advice.action_values.shape[1]
        require(world.n_states == self.n_world_states and int(n_ids) == self.n_ids
                and world.n_actions == m,
                f"this transfer run belongs to a target with {self.n_ids} ids in a world of "
                f"{self.n_world_states} states and {m} actions, not {n_ids} ids in one of "
                f"{world.n_states} states and {world.n_actions} actions")
        return self

    def bundles(self) -> tuple[kb.Advice, kb.IdentInputs, kb.IdentState]:
        """The kernel's advice, identification inputs and identification state."""
        return self.advice, self.ident, self.state

    def initial_q(self) -> np.ndarray:
        """The policy's initial Q row (SPEC 7 step 2)."""
        return self.policy.initial_q()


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
