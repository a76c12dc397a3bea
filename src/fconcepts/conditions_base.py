"""What a target condition is made of (:mod:`fconcepts.conditions`): its parameters, the
context it reads, the setup it returns, and the named condition itself.

:class:`ConditionParams` holds every parameter of the conditions, one field each (its defaults
those of the functions the conditions call); :class:`CaseContext` is what every run of a case
shares, computed once before the runs (the source, its hierarchy, the world, the perceptions);
:class:`RunSetup` is how one target run starts and acts; a :class:`Condition` is a name, a
description, whether it reads the true mapping, and how it sets up run k from the context and
run k's seed. The conditions themselves are in :mod:`fconcepts.conditions` (which registers
them all) and :mod:`fconcepts.conditions_identification`.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fconcepts import identification as ident
from fconcepts.bisimulation import bisimulation_metric
from fconcepts.errors import require
from fconcepts.hierarchy import Hierarchy
from fconcepts.source_model import SourceModel
from fconcepts.transfer import PolicyReuse, TransferPolicy
from fconcepts.worlds.base import FiniteWorld


def _default(fn, name: str):
    """The default of ``fn``'s keyword ``name``."""
    return inspect.signature(fn).parameters[name].default


@dataclass(frozen=True)
class ConditionParams:
    """The parameters of the conditions (:mod:`fconcepts.conditions`): every one a field.

    Parameters
    ----------
    localisation_eps : float
        localisation: share of the prior mixed into every prediction of the filter.
    localisation_c0 : float
        localisation: pseudo-count of the emission estimate (chosen on development root
        seed 0 among 1, 30, 300, 1000, 3000 and 1e6; docs/identification.md).
    localisation_kappa : float
        localisation: tempering exponent of the emission.
    localisation_prune : float
        localisation-sparse: a tracked source state whose mass falls below this times the
        uniform share (1 / the number of source states the prior covers) moves to the floor.
    localisation_expand : float
        localisation-sparse: a floor holding more than this share is spread back onto the
        prior's support as tracked mass.
    commit_c0 : float
        localisation-commit: the emission's pseudo-count (chosen on development root seed 0
        among 300, 1000, 3000, 1e4, 1e5 and 1e6; docs/identification.md, round 3).
    tight_prune : float
        localisation-commit-tight and -smooth: their sparse filter's pruning share, in place of
        ``localisation_prune`` (times the uniform share; chosen on development root seed 0
        among 0.1, 0.2, 0.3, 0.5, 0.7 and 1; docs/identification.md, round 3).
    budget_c0 : float
        localisation-commit-budget: its emission's pseudo-count, in place of ``commit_c0``
        (chosen with ``budget_eps`` and ``budget_expand`` on development root seed 0, 200 runs
        of each case, among 1000, 2000, 3000 and 1e4: the largest mean jumpstart share among
        the filters at no less than 0.275 of ``none``'s taxi steps per second;
        docs/identification.md, "The speed budget").
    budget_eps : float
        localisation-commit-budget: its filter's mixing share, in place of
        ``localisation_eps`` (chosen with ``budget_c0`` among 0.05 and 0.03).
    budget_expand : float
        localisation-commit-budget: its filter's expansion share, in place of
        ``localisation_expand`` (chosen with ``budget_c0`` among 0.7, 0.8 and 0.9).
    short_advice : int
        localisation-short: advise while a state's most-tried action has fewer visits than
        this (chosen on root seed 0 among 5, 8, 10 and H; docs/identification.md).
    signature_level : int
        reward-signature: the level whose concepts are matched.
    signature_noise : float
        reward-signature: observation noise variance added to a concept's spread.
    model_level : int
        model-matching: the level whose concepts make the abstract model.
    reuse_psi : float
        pi-reuse: probability of following the past policy at an episode's start.
    reuse_upsilon : float
        pi-reuse: decay of that probability per step.
    count_bonus_beta : float or None
        count-bonus: beta of the bonus beta / sqrt(C + 1) added to Q in action selection
        (None: the rule, the world's largest |reward|; see count_bonus_beta()).
    bisimulation_tol : float
        bisimulation: the metric's sweeps stop when none changes a distance by this much
        (in the units of d, the reward weight c_R = 1 - gamma times a reward).
    bisimulation_max_iter : int
        bisimulation: the most sweeps of the metric's fixed point.
    """

    # the defaults are those of the functions the conditions call (their one home)
    localisation_eps: float = _default(ident.localisation, "eps")
    localisation_c0: float = _default(ident.localisation, "c0")
    localisation_kappa: float = _default(ident.localisation, "kappa")
    localisation_prune: float = _default(ident.localisation, "prune")
    commit_c0: float = 1e4
    tight_prune: float = 0.3
    localisation_expand: float = _default(ident.localisation, "expand")
    budget_c0: float = 3000.0
    budget_eps: float = 0.03
    budget_expand: float = 0.9
    short_advice: int = 5
    signature_level: int = _default(ident.signature_identification, "level")
    signature_noise: float = _default(ident.signature_identification, "noise_var")
    model_level: int = _default(ident.model_matching, "level")
    reuse_psi: float = _default(PolicyReuse, "psi")
    reuse_upsilon: float = _default(PolicyReuse, "upsilon")
    count_bonus_beta: float | None = None
    bisimulation_tol: float = _default(bisimulation_metric, "tol")
    bisimulation_max_iter: int = _default(bisimulation_metric, "max_iter")

    def __post_init__(self) -> None:
        require(0.0 < self.localisation_eps < 1.0,
                f"localisation_eps must lie in (0, 1), got {self.localisation_eps}")
        require(self.localisation_c0 > 0.0 and self.localisation_kappa > 0.0
                and self.commit_c0 > 0.0,
                "localisation_c0, commit_c0 and localisation_kappa must be > 0")
        require(self.bisimulation_tol > 0.0, "bisimulation_tol must be > 0")
        require(self.tight_prune >= 0.0, f"tight_prune must be >= 0, got {self.tight_prune}")
        require(self.budget_c0 > 0.0 and 0.0 < self.budget_eps < self.budget_expand < 1.0,
                "localisation-commit-budget needs budget_c0 > 0 and 0 < budget_eps < "
                f"budget_expand < 1, got budget_c0 = {self.budget_c0}, budget_eps = "
                f"{self.budget_eps}, budget_expand = {self.budget_expand}")
        for name in ("short_advice", "signature_level", "model_level", "bisimulation_max_iter"):
            v = getattr(self, name)
            require(isinstance(v, int | np.integer) and v >= 1,
                    f"{name} must be an integer >= 1, got {v!r}")
        require(self.signature_noise > 0.0, "signature_noise must be > 0")
        require(0.0 <= self.reuse_psi <= 1.0 and 0.0 <= self.reuse_upsilon <= 1.0,
                "reuse_psi and reuse_upsilon must lie in [0, 1]")
        beta = self.count_bonus_beta
        require(beta is None or (isinstance(beta, int | float | np.integer | np.floating)
                                 and not isinstance(beta, bool) and np.isfinite(beta)
                                 and beta >= 0.0),
                "count_bonus_beta must be a finite number >= 0 (or None: the world's largest "
                f"|reward|), got {beta!r}")


@dataclass(frozen=True)
class CaseContext:
    """What every run of a case shares, computed once before the runs.

    ``source_percept`` and ``target_percept`` map world states to each agent's ids; only the
    known-mapping conditions and the measurements read the world state.
    """

    world: FiniteWorld
    hierarchy: Hierarchy
    source_Q: np.ndarray
    source_U: np.ndarray
    source_percept: np.ndarray
    target_percept: np.ndarray
    transfer_tau: float | None = None
    source_model: SourceModel | None = None  # the source's own empirical model (issue 7)
    params: ConditionParams = field(default_factory=ConditionParams)
    gamma: float | None = None  # the target learner's discount (optimistic's value bound)

    @property
    def n_target_ids(self) -> int:
        return int(self.target_percept.max()) + 1

    def policy(self, **kw) -> TransferPolicy:
        return TransferPolicy(self.hierarchy, tau=self.transfer_tau, **kw)

    def oracle_q(self) -> np.ndarray:
        """The source's Q carried to the target's ids through the true mapping (mean over the
        world states that share a target id)."""
        m = self.world.n_actions
        q_world = self.source_Q[self.source_percept]
        out = np.zeros((self.n_target_ids, m))
        np.add.at(out, self.target_percept, q_world)
        counts = np.bincount(self.target_percept, minlength=self.n_target_ids)
        return out / np.maximum(counts, 1)[:, None]

    def source_greedy(self) -> np.ndarray:
        """The source's greedy action in every world state (ties: lowest action)."""
        return self.source_Q[self.source_percept].argmax(axis=1).astype(np.int64)

    def source_points(self) -> tuple[np.ndarray, np.ndarray]:
        """The source's functional point (q, u) of every world state (eq. 6); states with
        L = 0 get q = 0, u = 0."""
        Q = self.source_Q[self.source_percept]
        U = self.source_U[self.source_percept]
        L = np.linalg.norm(Q, axis=1, keepdims=True)
        safe = np.where(L > 0, L, 1.0)
        return np.where(L > 0, Q / safe, 0.0), np.where(L > 0, U / safe, 0.0)


@dataclass(frozen=True)
class RunSetup:
    """How one target run starts and acts: its initial Q, a transfer policy, a policy reuse,
    and the beta of a visit-count exploration bonus (``QLearner.learn(count_bonus=...)``; 0:
    none)."""

    q_init: np.ndarray | None = None
    transfer: TransferPolicy | None = None
    reuse: PolicyReuse | None = None
    count_bonus: float = 0.0


@dataclass(frozen=True)
class Condition:
    """A named condition: its description and how it sets up a run.

    ``uses_mapping``: it reads what the paper's target cannot know (a reference, never the
    method), which ``knows`` names for the reports; ``applies``, when given, says why the
    condition cannot run on a world (None: it can), and the protocol leaves it out of that
    case, reported "n/a" with the reason (:func:`fconcepts.conditions.not_applicable`)."""

    name: str
    description: str
    uses_mapping: bool
    setup: Callable[[CaseContext, np.random.SeedSequence], RunSetup]
    knows: str = "the true state mapping"
    applies: Callable[[FiniteWorld], str | None] | None = None
