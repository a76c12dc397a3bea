"""Mapping-free identification (issue 7): what the source publishes beside its concepts, and
how the target uses it to find "its" concept or source state from its own experience.

The source publishes only things computed from its *own* experience, indexed by its own
anonymous state ids ``x`` (never a world state):

- :class:`~fconcepts.source_model.SourceModel` (its home: :mod:`fconcepts.source_model`;
  importable from here too): its empirical model, for each ``(x, a)`` the outcomes it saw, as
  frequencies of ``(x', r)`` (``x' = -1``: the episode ended). It is built from the outcome
  counts of the source's learning (:meth:`fconcepts.learning.QLearner.learn` with
  ``record_outcomes``); decoding an outcome index into ``(x', r)`` is reading the source's own
  log of what it saw.
- :func:`concept_norms`: the mean norm ``L`` of the source's Q over the states a concept covers,
  to put a concept's unit-length ``action_values`` back in the source's units.
- :func:`reward_signatures`: per concept, the mean and spread of the immediate reward per action
  over the states it covers.

:class:`Identification` holds the kernel's identification inputs
(:mod:`fconcepts._kernels.identification`) and makes each run's own identification state; a
:class:`fconcepts.transfer.TransferPolicy` carries it. See ``docs/identification.md`` for the
methods and their results.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fconcepts._kernels import bundles as kb
from fconcepts._kernels.identification import (
    IDENT_LOCALISE,
    IDENT_NONE,
    IDENT_SIGNATURE,
    REWARD_TOL,
)
from fconcepts.errors import require
from fconcepts.source_model import SourceModel

MAX_REWARD_CLASSES = 64  # beyond this many distinct rewards the filter keeps its generic loop


def _by_reward(model: SourceModel) -> tuple[np.ndarray, ...]:
    """The model's non-final outcomes split by reward value for the filter's fast path
    (:func:`fconcepts._kernels.identification.filter_step`): the distinct rewards, and per
    ``(reward c, action a, state x)`` row ``(c * m + a) * X + x`` the outcomes of ``(x, a)``
    with that reward, in the model's order. No reward classes (generic loop only) when the
    model has more than ``MAX_REWARD_CLASSES`` distinct rewards."""
    X, m = model.n_states, model.n_actions
    keep = model.next >= 0
    rew = np.unique(model.r[keep])
    if rew.size > MAX_REWARD_CLASSES:
        return np.zeros(0), np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0)
    row = np.repeat(np.arange(X * m), np.diff(model.off))  # x * m + a of every outcome
    x, a = row // m, row % m
    c = np.searchsorted(rew, model.r)
    key = ((c * m + a) * X + x)[keep]
    order = np.flatnonzero(keep)[np.argsort(key, kind="stable")]
    off = np.zeros(rew.size * m * X + 1, np.int64)
    off[1:] = np.cumsum(np.bincount(key, minlength=rew.size * m * X))
    return (rew.astype(np.float64), off, np.ascontiguousarray(model.next[order], np.int64),
            np.ascontiguousarray(model.p[order], np.float64))


def concept_states(hierarchy) -> list[np.ndarray]:
    """The source states covered by every concept row of ``hierarchy.to_arrays()``."""
    return [c.states for lev in hierarchy.levels for c in lev.concepts]


def concept_norms(hierarchy, source_Q: np.ndarray) -> np.ndarray:
    """Per concept row: the mean ``L = ||Q_x||`` of the states it covers (1 if it covers none)."""
    L = np.linalg.norm(np.asarray(source_Q, np.float64), axis=1)
    return np.array([L[st].mean() if st.size else 1.0 for st in concept_states(hierarchy)])


def scaled_arrays(arrays, norms: np.ndarray):
    """``arrays`` with every concept's ``action_values`` times its ``norms`` entry."""
    return arrays._replace(action_values=np.ascontiguousarray(
        arrays.action_values * np.asarray(norms)[:, None]))


def reward_signatures(hierarchy, model: SourceModel) -> tuple[np.ndarray, ...]:
    """Per concept row: mean reward per action over its states (each state weighs one), the
    spread (mean within-state variance plus between-state variance), and log prior (log of
    states covered). An action none of its states tried gets the mean over all states and a
    spread of 1e4 (uninformative)."""
    mu_x, var_x = model.mean_reward()
    g_mu = np.nanmean(mu_x, axis=0)
    states = concept_states(hierarchy)
    m = model.n_actions
    mean = np.zeros((len(states), m))
    var = np.full((len(states), m), 1e4)
    mean[:] = g_mu
    for c, st in enumerate(states):
        if not st.size:
            continue
        mu, v = mu_x[st], var_x[st]
        ok = ~np.isnan(mu)
        for i in range(m):
            if ok[:, i].any():
                mean[c, i] = mu[ok[:, i], i].mean()
                var[c, i] = (v[ok[:, i], i] + (mu[ok[:, i], i] - mean[c, i]) ** 2).mean()
    logprior = np.log(np.maximum([st.size for st in states], 1).astype(float))
    return mean, var, logprior


@dataclass(frozen=True, eq=False)
class Identification:
    """The kernel's identification inputs (see :mod:`fconcepts._kernels.identification`).

    Built by :func:`signature_identification` or :func:`localisation`; every array is indexed
    by concept rows or by the source's own ids, never by a world state. It holds no per-run
    state (one is shared by all runs of a case): :meth:`start_state` makes a run's own.
    """

    mode: int = IDENT_NONE
    eps: float = 0.0
    c0: float = 1.0
    kappa: float = 1.0
    noise_var: float = 1.0
    sig_level: int = 1
    sig_mean: np.ndarray | None = None
    sig_var: np.ndarray | None = None
    sig_logprior: np.ndarray | None = None
    model: SourceModel | None = None
    src_q: np.ndarray | None = None
    prior: np.ndarray | None = None
    sample: bool = False
    gate: float = 0.0
    truth: np.ndarray | None = None  # oracle-state only: source id per world state
    sparse: bool = False  # localisation: the sparse filter (fconcepts._kernels.sparse_filter)
    sp_prune: float = 0.1  # times the uniform share 1 / |prior's support|
    sp_expand: float = 0.5
    commit: bool = False  # sparse filter: advise with a committed hypothesis
    start_prior: np.ndarray | None = None  # sparse filter: (X,) where episodes start
    lazy: bool = False  # committed hypotheses: the filter rests where the advice has ended
    smooth: bool = False  # sparse filter: smoothing of the soft counts at an episode's end
    commit_mode: bool = False  # committed hypotheses: the posterior's mode, not a draw

    def pruning_share(self) -> float:
        """The sparse filter's pruning share: ``sp_prune`` times the uniform share, 1 / the
        number of source states the prior covers."""
        return float(self.sp_prune) / max(int(np.count_nonzero(self.prior)), 1)

    def kernel_bundle(self, n_actions: int) -> kb.IdentInputs:
        """The kernel's :class:`~fconcepts._kernels.bundles.IdentInputs`: the mode, every
        option by name, and the source's arrays (empty where the mode has none)."""
        f = kb.kernel_array  # one kind of array, one compiled kernel
        e1, e2 = np.zeros(0), np.zeros((0, n_actions))
        sig = [f(a, dtype=np.float64) if a is not None else e for a, e in
               ((self.sig_mean, e2), (self.sig_var, e2), (self.sig_logprior, e1))]
        if self.mode == IDENT_LOCALISE:
            mod = self.model
            require(mod.n_actions == n_actions, "the source model has another number of actions")
            loc = (f(mod.off, dtype=np.int64), f(mod.p, dtype=np.float64),
                   f(mod.next, dtype=np.int64), f(mod.r, dtype=np.float64),
                   *_by_reward(mod), f(self.src_q, dtype=np.float64),
                   f(self.prior, dtype=np.float64))
        else:
            i0, i1 = np.zeros(0, np.int64), np.zeros(1, np.int64)
            loc = (i1, e1, i0, e1, e1, i1, i0, e1, e2, e1)
        sparse = self.mode == IDENT_LOCALISE and self.sparse
        return kb.IdentInputs(int(self.mode), float(self.eps), float(self.c0),
                              float(self.kappa), float(self.noise_var), bool(self.sample),
                              float(self.gate), int(self.sig_level), *sig, *loc,
                              np.zeros(0, np.int64) if self.truth is None
                              else f(self.truth, dtype=np.int64),
                              *(self._floor_arrays(loc[4:8]) if sparse else ()))

    def _floor_arrays(self, by_reward) -> tuple:
        """The sparse filter's options and what its floor needs of the prior (see
        :class:`~fconcepts._kernels.bundles.IdentInputs`), from the model split by reward."""
        rew, off, _, p = by_reward
        X, m = self.model.n_states, self.model.n_actions
        n_rows = off.size - 1
        row_mass = np.bincount(np.repeat(np.arange(n_rows), np.diff(off)), weights=p,
                               minlength=n_rows)
        floor_like = (row_mass.reshape(rew.size * m, X) @ self.prior).astype(np.float64)
        best = np.argmax(self.src_q, axis=1)
        prior_best = np.bincount(best, weights=self.prior, minlength=m).astype(np.float64)
        return (True, self.pruning_share(), float(self.sp_expand),
                np.ascontiguousarray(floor_like), np.ascontiguousarray(self.prior @ self.src_q),
                prior_best, np.cumsum(self.prior), np.flatnonzero(self.prior > 0.0),
                bool(self.commit), *self._start_arrays(), bool(self.lazy), bool(self.smooth),
                bool(self.commit_mode))

    def _start_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The start-state prior's support and weights (empty: an episode starts from the
        prior's floor)."""
        if self.start_prior is None:
            return np.zeros(0, np.int64), np.zeros(0)
        sup = np.flatnonzero(self.start_prior > 0.0)
        return sup.astype(np.int64), np.ascontiguousarray(self.start_prior[sup],
                                                          dtype=np.float64)

    def start_state(self, n_ids: int, n_actions: int) -> kb.IdentState:
        """A fresh identification state for one target run with ``n_ids`` ids: zero reward
        sums (reward-signature) or zero soft counts over the source's states (localisation)."""
        e2 = np.zeros((0, 0))
        if self.mode == IDENT_LOCALISE:
            extra = (np.zeros(n_ids), np.zeros(n_ids)) if self.sparse else ()
            return kb.IdentState(e2, e2, np.zeros((n_ids, self.n_source_states)),
                                 np.zeros(n_ids), *extra)
        if self.mode == IDENT_SIGNATURE:
            shape = (n_ids, n_actions)
            return kb.IdentState(np.zeros(shape), np.zeros(shape), e2, np.zeros(0))
        return kb.no_identification_state()

    @property
    def n_source_states(self) -> int:
        return 0 if self.prior is None else int(self.prior.size)


def signature_identification(hierarchy, model: SourceModel, level: int = 1,
                             noise_var: float = 1.0) -> Identification:
    """reward-signature: concepts of ``level`` matched by their reward signatures."""
    require(1 <= level <= hierarchy.n_levels, f"level must lie in 1..{hierarchy.n_levels}")
    require(noise_var > 0, "noise_var must be positive")
    mean, var, logprior = reward_signatures(hierarchy, model)
    return Identification(IDENT_SIGNATURE, noise_var=float(noise_var), sig_level=int(level),
                          sig_mean=mean, sig_var=var, sig_logprior=logprior)


def localisation(model: SourceModel, source_Q: np.ndarray, eps: float = 0.05,
                 c0: float = 1000.0, kappa: float = 1.0, sample: bool = False,
                 prior: np.ndarray | None = None, gate: float = 0.0, sparse: bool = False,
                 prune: float = 0.1, expand: float = 0.5,
                 commit: bool = False, start: bool = False,
                 lazy: bool = False, smooth: bool = False,
                 commit_mode: bool = False) -> Identification:
    """localisation: along each episode, filter a posterior over the source's own states with
    its empirical model, the target's ids being emissions whose probabilities are learnt
    online (soft counts, pseudo-count ``c0``); act on the posterior mean of ``source_Q``
    (source units). ``eps`` mixes the prior into every prediction; ``kappa`` tempers the
    emission. The prior is uniform over the states the source tried (or ``prior``, one
    weight per model state, normalised here). ``sample``: act on the
    values of one source state drawn from the posterior at each advised step instead of the
    posterior mean (posterior / Thompson sampling). ``gate`` in [0, 1]: advise only when the
    posterior puts at least this mass on one action being the source's greedy one (0: always);
    otherwise the learner's own softmax chooses. ``sparse``: the sparse filter
    (:mod:`fconcepts._kernels.sparse_filter`: the posterior on its support, the floor in
    closed form; another filter, so other numbers), pruning a tracked state whose mass falls
    below ``prune`` times the uniform share (1 / the number of states the prior covers) and
    expanding the floor when it holds more than ``expand`` of the mass; it needs ``kappa =
    1`` and a model with at most ``MAX_REWARD_CLASSES`` distinct rewards. ``commit`` (sparse
    filter only): advise with the values of one source state drawn from the posterior at an
    episode's start and carried through the model with each step (the successor the filter
    believes most), drawn again when the filter has ruled all its successors out (posterior
    sampling per hypothesis, not per step). ``start`` (sparse filter only): each episode's
    belief starts from the source's own start-state counts (``model.starts``), normalised,
    instead of the prior: the start-state prior. ``lazy`` (committed hypotheses only): the
    filter rests while the target is in an id whose advice has ended, the hypothesis carried
    by the source's model alone, and resumes from it at the next id still advised (the
    resting filter). ``smooth`` (sparse filter only): at an episode's end a backward pass
    corrects the soft counts its steps recorded to the smoothed posterior
    (:mod:`fconcepts._kernels.smoothing`), so that what a later step reveals reaches the
    ids visited before it. ``commit_mode`` (committed hypotheses only): each hypothesis, at an
    episode's start and when the filter rules the last one out, is the posterior's most
    believed tracked state (the first of equal ones) instead of a draw; with nothing
    tracked, a draw from the floor."""
    require(0.0 < eps < 1.0 and c0 > 0.0 and kappa > 0.0, "need 0 < eps < 1, c0 > 0, kappa > 0")
    require(sparse or not commit, "committed hypotheses need the sparse filter (sparse=True)")
    require(sparse or not start, "the start-state prior needs the sparse filter (sparse=True)")
    require(sparse or not smooth, "smoothing (smooth=True) needs the sparse filter "
            "(sparse=True)")
    require(commit or not lazy, "the resting filter (lazy=True) needs committed hypotheses "
            "(commit=True)")
    require(commit or not commit_mode, "the posterior's mode as the hypothesis "
            "(commit_mode=True) needs committed hypotheses (commit=True)")
    require(not start or (model.starts is not None and model.starts.sum() > 0),
            "the start-state prior needs the source's start counts (SourceModel.starts: "
            "build the model with from_outcome_counts(..., starts=result.start_counts))")
    require(not (commit and sample), "committed hypotheses and per-step posterior sampling "
            "exclude each other: choose one")
    if sparse:
        require(kappa == 1.0, f"the sparse filter needs kappa = 1 (its floor's closed form), "
                f"got kappa = {kappa}; use the dense filter for another kappa")
        require(prune >= 0.0 and eps < expand < 1.0,
                f"the sparse filter needs prune >= 0, expand < 1 and eps < expand, got prune "
                f"= {prune}, eps = {eps}, expand = {expand}")
        rew = np.unique(model.r[model.next >= 0])
        require(rew.size <= MAX_REWARD_CLASSES and bool(np.all(np.diff(rew) > 2 * REWARD_TOL)),
                f"the sparse filter needs at most {MAX_REWARD_CLASSES} distinct rewards, each "
                f"more than {2 * REWARD_TOL} apart; this source's model has {rew.size}: use "
                "the dense filter")
    require(0.0 <= gate <= 1.0, f"gate must lie in [0, 1], got {gate}")
    Q = np.ascontiguousarray(source_Q, dtype=np.float64)
    require(Q.shape == (model.n_states, model.n_actions), "source_Q must match the model")
    if prior is None:
        tried = model.visits.sum(axis=1) > 0
        prior = tried / max(int(tried.sum()), 1)
    else:
        prior = np.asarray(prior, np.float64)
        require(prior.shape == (model.n_states,) and bool(np.all(prior >= 0))
                and prior.sum() > 0, "prior must hold one non-negative weight per model state")
        prior = prior / prior.sum()
    loc = Identification(IDENT_LOCALISE, eps=float(eps), c0=float(c0), kappa=float(kappa),
                         model=model, src_q=Q, prior=prior.astype(float), sample=bool(sample),
                         gate=float(gate), sparse=bool(sparse), sp_prune=float(prune),
                         sp_expand=float(expand), commit=bool(commit), lazy=bool(lazy),
                         smooth=bool(smooth), commit_mode=bool(commit_mode),
                         start_prior=model.starts / model.starts.sum() if start else None)
    # the pruning share below the expansion's
    require(not sparse or loc.pruning_share() < expand,
            f"the sparse filter's pruning share (prune = {prune} times 1 / "
            f"{int(np.count_nonzero(prior))}, the uniform share) must lie below expand = "
            f"{expand}: lower prune or raise expand")
    return loc


def oracle_state(base: Identification, source_percept: np.ndarray) -> Identification:
    """oracle-state (known mapping, diagnostic only): ``base`` (a localisation) with the
    belief replaced, at every step, by the point mass on the source's id of the true world
    state (``source_percept[s_w]``). The advice, its schedule, hand-over, gate and units stay
    ``base``'s, so that the gap between the two measures the identification alone."""
    require(base.mode == IDENT_LOCALISE, "oracle_state needs a localisation identification")
    truth = np.ascontiguousarray(source_percept, dtype=np.int64)
    require(truth.ndim == 1 and truth.size >= 1 and int(truth.min()) >= 0
            and int(truth.max()) < base.model.n_states,
            "source_percept must map every world state to a source id of the model")
    return replace(base, truth=truth)


def abstract_model(hierarchy, model: SourceModel, level: int = 1) -> tuple[SourceModel,
                                                                          np.ndarray]:
    """The source's empirical model lumped onto the concepts of ``level``: abstract state
    ``c`` is a concept (its states' outcomes pooled, weighted by the source's visits), and
    every source state no concept covers (not a functional point) stays a state of its own.
    Returns the model and the map source state -> abstract state."""
    require(1 <= level <= hierarchy.n_levels, f"level must lie in 1..{hierarchy.n_levels}")
    concepts = hierarchy.levels[level - 1].concepts
    label = np.full(model.n_states, -1, np.int64)
    for i, c in enumerate(concepts):
        label[np.asarray(c.states, np.int64)] = i
    loose = np.flatnonzero(label < 0)
    label[loose] = len(concepts) + np.arange(loose.size)
    n_abs = len(concepts) + loose.size
    m = model.n_actions
    row = np.repeat(np.arange(model.n_states * m), np.diff(model.off))
    count = model.p * model.visits.reshape(-1)[row]
    x2 = np.where(model.next >= 0, label[np.maximum(model.next, 0)], -1)
    return SourceModel.from_log(label[row // m], row % m, x2, model.r, count, n_abs,
                                m), label


def model_matching(hierarchy, model: SourceModel, source_Q: np.ndarray, level: int = 1,
                   **kw) -> Identification:
    """model-matching: the localisation filter over the abstract model of the concepts of
    ``level`` (:func:`abstract_model`): the target matches its transitions and rewards with
    the concepts' pooled dynamics (in the spirit of bisimulation) instead of the source's
    single states, and acts on the mean source Q of the states of the concepts it believes
    in. The prior weighs each concept by the states it covers; ``kw`` go to
    :func:`localisation`."""
    abs_model, label = abstract_model(hierarchy, model, level)
    Q = np.asarray(source_Q, np.float64)
    size = np.bincount(label, minlength=abs_model.n_states).astype(float)
    q_abs = np.zeros((abs_model.n_states, Q.shape[1]))
    np.add.at(q_abs, label, Q)
    q_abs /= np.maximum(size, 1.0)[:, None]
    tried = abs_model.visits.sum(axis=1) > 0
    return localisation(abs_model, q_abs, prior=size * tried, **kw)
