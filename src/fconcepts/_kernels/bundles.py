"""The learner kernel's arguments, grouped by meaning (STYLE 16): numba named tuples.

A jitted function takes a few of these bundles instead of dozens of positional arrays; adding
an option adds a field here (and where the Python API fills it), not a parameter in five
signatures. Named tuples are used because numba compiles them with ``cache=True`` (jitclass
and structref do not cache); they are immutable, but the arrays they hold are updated in place
where a field says so.

Which module fills which bundle:

- :class:`World`, :class:`Sensor`, :class:`Tables`, :class:`LearnParams`, :class:`Outputs`:
  :mod:`fconcepts.learning` (the learner and the world it acts in);
- :class:`Advice`: :mod:`fconcepts.transfer` (a ``TransferPolicy``'s run);
- :class:`IdentInputs`, :class:`IdentState`: :mod:`fconcepts.identification`;
- :class:`Reuse`: :mod:`fconcepts.learning`, from a ``PolicyReuse`` (:mod:`fconcepts.transfer`).

The ``no_*`` functions below (plain Python) build the bundle of an option that is off, with
empty arrays of the dtypes and dimensions the kernel is compiled for.

What a bundle costs. Numba counts the references of every array a function receives or takes
out of a tuple: an incref and a decref each (atomic operations), so that a per-step call with a
bundle of ten arrays would cost more than the work it does. Two rules keep bundles free:

- the per-step functions that take bundles (:mod:`fconcepts._kernels.world`,
  :mod:`~fconcepts._kernels.advice`, :mod:`~fconcepts._kernels.identification`) are compiled
  with numba's ``_nrt=False``: they borrow their arguments without counting. That is safe
  because they neither allocate (numba refuses to compile an allocation there) nor return an
  array (the one thing such a function must never do: its caller would release a reference
  it never got);
- :func:`fconcepts._kernels.learning.run_episodes` takes the arrays its loop reads out of
  their bundles once, before the loop.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fconcepts._kernels.advice import HANDOVER_OFF, LEVEL_PAPER, QUERY_OWN
from fconcepts._kernels.identification import IDENT_NONE

_E1, _I0 = np.zeros(0), np.zeros(0, np.int64)  # the empty defaults of options that are off


class World(NamedTuple):
    """A world the kernels step through :mod:`fconcepts._kernels.world`.

    ``kind`` selects how: ``WORLD_TABLES`` samples the flat outcome lists below (SPEC 1);
    ``WORLD_STEPPED`` (Mountain Car, SPEC 9) integrates its equations on the float state with
    ``params`` and numbers the cell it reaches by ``pos_edges`` and ``vel_edges``; its outcome
    lists are a sampled model of it, read only to count outcomes. See
    :mod:`fconcepts._kernels.world`. The last three fields are empty for the tables kind.
    """

    kind: int  # WORLD_TABLES
    n_actions: int
    offsets: np.ndarray  # (S_w * m + 1,) int64: outcomes of (s, a) are offsets[s*m+a]:...+1
    prob: np.ndarray  # (K,) float64, probability of each outcome
    next_state: np.ndarray  # (K,) int64
    reward: np.ndarray  # (K,) float64
    terminal: np.ndarray  # (K,) bool
    start_cdf: np.ndarray  # (S_w,) float64, the cumulative start distribution
    # (K,) bool: the outcome counts as success, the goal reached (FiniteWorld.success;
    # the terminal flags where the world gives no predicate); read by goal_reached
    success: np.ndarray
    # WORLD_STEPPED: force, gravity, min/max position, max speed, goal position, goal
    # velocity, start low/high (fconcepts._kernels.world.P_*)
    params: np.ndarray = np.zeros(0)
    # WORLD_STEPPED: the sorted inner edges of the world's cells along position and velocity;
    # cell (i, j) of a state (i, j the number of edges <= its position, velocity) is world
    # state i * (len(vel_edges) + 1) + j
    pos_edges: np.ndarray = np.zeros(0)
    vel_edges: np.ndarray = np.zeros(0)


class Sensor(NamedTuple):
    """An agent's perception: world state -> the agent's own id (SPEC 1), by ``kind``."""

    kind: int  # SENSOR_TABLE
    table: np.ndarray  # (S_w,) int64: the id of each world state


class Tables(NamedTuple):
    """The learner's tables, shape (n_ids, m) each, updated in place (SPEC 2)."""

    Q: np.ndarray
    U: np.ndarray
    C: np.ndarray  # int64 visit counts
    mean: np.ndarray  # Welford mean of the TD targets of each pair
    m2: np.ndarray  # Welford sum of squared deviations


class LearnParams(NamedTuple):
    """The learner's parameters (SPEC 2) and what one kernel call runs."""

    alpha: float
    gamma: float
    K: float  # U = var / (K C + 1) (eq. 5)
    U0: float  # U of a pair with fewer than two targets
    tau_scale: float  # tau = tau_scale * exp(-tau_decay * n) + tau_min
    tau_decay: float
    tau_min: float
    tau_by_steps: bool  # n counts steps (else finished episodes)
    max_steps: int  # step cap of an episode
    n_episodes: int  # episodes of this call
    counter0: int  # n at the start of this call (episodes or steps already done)
    # count-bonus (exploration-only control): the learner's own softmax is over
    # Q(s, a) + count_bonus / sqrt(C(s, a) + 1); 0: the paper's learner (SPEC 2)
    count_bonus: float


class Advice(NamedTuple):
    """A source hierarchy and the schedule by which it advises the target (SPEC 7).

    ``H = 0`` turns transfer off. Concept rows: ``level_offsets[l-1]:level_offsets[l]`` are
    level l's.
    """

    H: int  # number of levels
    # the concepts as the lookup reads them, one block per level (fconcepts.transfer.
    # concept_blocks): level l's block starts at block_offsets[l - 1] and holds 2 m rows of
    # p = (block_offsets[l] - block_offsets[l - 1]) / (2 m) entries: the eq. 11 centres of its
    # concepts, one row per action, then their 1 / (center_u + 1) (eq. 15's form); p is the
    # level's number of concepts rounded up to a multiple of PAD (padding: centre 0, weight 1)
    centers: np.ndarray  # float64
    block_offsets: np.ndarray  # (H + 1,) int64
    action_values: np.ndarray  # (n_concepts, m) what a concept advises
    level_offsets: np.ndarray  # (H + 1,) int64
    top: int  # the top concept's row (advises a state with L = 0)
    tau: float  # temperature of advised choices; <= 0: the learner's own
    level_mode: int  # LEVEL_PAPER (level H - M) or LEVEL_FLAT (level 1)
    query_mode: int  # QUERY_OWN (the target's point) or QUERY_GIVEN (diagnostic)
    query_q: np.ndarray  # (S_w, m) with QUERY_GIVEN: the point of each *world* state
    query_u: np.ndarray  # (S_w, m)
    advise_visits: int  # advise a state while M < this (the paper: H; 0 without transfer)
    fade: bool  # take the advice only with probability 1 - M / advise_visits
    handover: int  # HANDOVER_* code: what happens to Q(s) when the advice of s ends


class IdentInputs(NamedTuple):
    """Mapping-free identification (issue 7; :mod:`fconcepts._kernels.identification`): its
    mode, every option, and what the source published, indexed by concept rows or the
    source's own ids ``x``, never by a world state."""

    mode: int  # IDENT_NONE, IDENT_SIGNATURE or IDENT_LOCALISE
    eps: float  # localisation: prediction floor (the prior mixed into every prediction)
    c0: float  # localisation: pseudo-count of the emission estimate
    kappa: float  # localisation: tempering exponent of the emission
    noise_var: float  # reward-signature: noise variance added to a concept's spread
    sample: bool  # localisation: act on one source state drawn from the posterior
    gate: float  # localisation: advise only with this posterior mass on one greedy action
    sig_level: int  # reward-signature: the level whose concepts are matched
    sig_mean: np.ndarray  # (n_concepts, m) mean reward per action of each concept
    sig_var: np.ndarray  # (n_concepts, m) its spread
    sig_logprior: np.ndarray  # (n_concepts,)
    mod_off: np.ndarray  # (X * m + 1,) int64: the source's empirical model, CSR per (x, a)
    mod_p: np.ndarray  # outcome frequency
    mod_next: np.ndarray  # int64 next source id, -1 when the episode ended
    mod_r: np.ndarray  # reward
    # the same model split by reward (the filter's fast path; see filter_step): for each
    # distinct reward rew[c] of a non-final outcome, the non-final outcomes of (x, a) with
    # that reward are cls_off[(c * m + a) * X + x]:...+1 of cls_next, cls_p (their order kept)
    rew: np.ndarray  # (n_rewards,) float64
    cls_off: np.ndarray  # (n_rewards * m * X + 1,) int64
    cls_next: np.ndarray  # int64
    cls_p: np.ndarray  # float64
    src_q: np.ndarray  # (X, m) the source's Q over its own ids
    prior: np.ndarray  # (X,) prior over the source's ids
    # oracle-state (known mapping, a diagnostic; the evidence issue): the source's id of every
    # world state, so that the belief is the true state's point mass; empty: the filter
    truth: np.ndarray  # (S_w,) int64
    # the sparse filter (issue 14; fconcepts._kernels.sparse_filter), off by default: its
    # rules (pruning share, expansion share) and what the floor needs of the prior, in closed
    # form: the likelihood of each (reward class, action) under the prior, the prior's mean
    # source values, its mass per source greedy action, its cumulative weights, its support
    sparse: bool = False
    sp_prune: float = 0.0
    sp_expand: float = 1.0
    floor_like: np.ndarray = _E1  # (n_rewards * m,) L(c, a) at c * m + a
    prior_q: np.ndarray = _E1  # (m,)
    prior_best: np.ndarray = _E1  # (m,)
    prior_cdf: np.ndarray = _E1  # (X,)
    prior_sup: np.ndarray = _I0  # int64 source states with prior > 0
    # committed hypotheses (sparse filter only): advise with one source state drawn from the
    # posterior and carried through the model until the filter rules it out
    commit: bool = False
    # the start-state prior (sparse filter only): an episode's belief starts on these source
    # states with these weights (the source's own start counts) instead of the prior's floor;
    # empty: the floor
    start_sup: np.ndarray = _I0  # int64
    start_p: np.ndarray = _E1  # float64, summing to 1
    # the resting filter (committed hypotheses only): the filter rests while the target is in
    # an id whose advice has ended, the hypothesis carried by the model alone
    lazy: bool = False
    # smoothing (sparse filter only): at an episode's end, a backward pass over its filtered
    # steps corrects the soft counts they recorded to the smoothed posterior
    # (fconcepts._kernels.smoothing)
    smooth: bool = False
    # committed hypotheses: the posterior's most believed tracked state instead of a draw
    # (fconcepts._kernels.hypothesis.sparse_hypothesis)
    commit_mode: bool = False


class IdentState(NamedTuple):
    """The target's identification state of one run, updated in place; created for each run
    by the transfer policy (never shared by runs)."""

    rsum: np.ndarray  # (n_ids, m) reward-signature: sum of rewards per (s, a)
    rsq: np.ndarray  # (n_ids, m) and of squared rewards
    belief: np.ndarray  # (n_ids, X) localisation: soft counts of the emission estimate
    belief_tot: np.ndarray  # (n_ids,) filtered visits per id
    # the sparse filter: belief holds the tracked part's soft counts, these the floor's
    belief_floor: np.ndarray = _E1  # (n_ids,) floor mass counted per id
    smax: np.ndarray = _E1  # (n_ids,) the largest tracked soft count per id


class SparseBelief(NamedTuple):
    """The sparse filter's belief (:mod:`fconcepts._kernels.sparse_filter`): tracked source
    states ``x[:n[0]]`` with masses ``w``, ``mark[x]`` their place in the list (-1: not on
    it), the floor's mass ``lam[0]``; ``nx, nw, nmark`` the same for a prediction; with
    smoothing, ``e[i]`` the emission factor of the last recorded id on tracked state ``i``."""

    x: np.ndarray  # (X,) int64
    w: np.ndarray  # (X,)
    mark: np.ndarray  # (X,) int64, -1 outside the list
    nx: np.ndarray  # (X,) int64
    nw: np.ndarray  # (X,)
    nmark: np.ndarray  # (X,) int64
    n: np.ndarray  # (1,) int64
    lam: np.ndarray  # (1,)
    e: np.ndarray  # (X,) with smoothing (empty without)


_NO_SB = SparseBelief(_I0, _E1, _I0, _I0, _E1, _I0, np.zeros(1, np.int64), np.zeros(1), _E1)


class Trail(NamedTuple):
    """One episode's filtered steps, for smoothing (:mod:`fconcepts._kernels.smoothing`):
    step ``t`` recorded id ``s[t]`` on the tracked states ``x[off[t]:off[t + 1]]`` with masses
    ``w`` and emission factors ``e``, reached by action ``a[t]`` with reward class ``c[t]``
    (-1: the episode's start, a resumption or the prior's fall-back, where the chain breaks);
    ``b`` the backward messages, ``g`` dense scratch over the source's states (zero between
    uses), ``n = (steps, entries)``."""

    s: np.ndarray  # (T,) int64
    a: np.ndarray  # (T,) int64
    c: np.ndarray  # (T,) int64
    off: np.ndarray  # (T + 1,) int64
    x: np.ndarray  # (K,) int64
    w: np.ndarray  # (K,)
    e: np.ndarray  # (K,)
    b: np.ndarray  # (K,)
    g: np.ndarray  # (X,)
    n: np.ndarray  # (2,) int64


class Reuse(NamedTuple):
    """pi-reuse of a past policy over *world* states (Fernandez and Veloso 2006)."""

    policy: np.ndarray  # (S_w,) int64 action per world state; empty: off
    psi0: float  # reuse probability at the start of every episode
    upsilon: float  # its decay per step


class Outputs(NamedTuple):
    """What the kernel records, written in place; ``optimal`` is the measuring stick of
    ``advised_optimal`` (read only to score the advice; the agent never acts on it)."""

    optimal: np.ndarray  # (S_w, m) bool, optimal actions; no rows: no scoring
    returns: np.ndarray  # (n_episodes,) float64
    lengths: np.ndarray  # (n_episodes,) int64
    cut: np.ndarray  # (n_episodes,) bool: hit max_steps
    advised: np.ndarray  # (n_episodes,) int64 advised steps
    advised_optimal: np.ndarray  # (n_episodes,) int64 advised steps whose best is optimal
    level_advised: np.ndarray  # (H + 1,) int64 advised steps per level (accumulated)
    level_optimal: np.ndarray  # (H + 1,) int64 and how many advised an optimal best action
    outcome_counts: np.ndarray  # (K,) int64 outcomes drawn (tables worlds); empty: off
    start_counts: np.ndarray = _I0  # (n_ids,) int64 each id's episode starts; empty: off


class Scratch(NamedTuple):
    """Scratch space of one kernel call (allocated inside it; nothing survives the call)."""

    point_q: np.ndarray  # (m,) the target's functional point q of a state
    point_w: np.ndarray  # (m,) and 1 / (u + 1)
    dist: np.ndarray  # (n_concepts + PAD,) squared distances of a level's concepts
    buf: np.ndarray  # (m,) softmax weights, gate masses
    adv: np.ndarray  # (m,) the values localisation advises
    filt: np.ndarray  # (X,) localisation: the filter of the current state
    pred: np.ndarray  # (X,) and its prediction of the next
    sb: SparseBelief = _NO_SB  # the sparse filter's belief (empty: off)


def kernel_array(a, dtype) -> np.ndarray:
    """``a`` as the kernels are given arrays: of ``dtype``, C-contiguous and writable (a copy
    only where it is not). Numba types a read-only or a Fortran-ordered array apart from a
    plain one and compiles the whole kernel again for it (about 20 s for
    :func:`~fconcepts._kernels.learning.run_episodes`). The sensor's and the identification's
    arrays, which some callers hold read-only (a percept, oracle-state's truth), go through
    here; the values are the same."""
    return np.require(a, dtype, ("C_CONTIGUOUS", "WRITEABLE"))


def sparse_belief(n_x: int) -> SparseBelief:
    """An empty sparse belief over ``n_x`` source states (plain Python; the kernel makes its
    own)."""
    i, f = np.full(n_x, -1, np.int64), np.zeros(n_x)
    return SparseBelief(i.copy(), f.copy(), i.copy(), i.copy(), f.copy(), i.copy(),
                        np.zeros(1, np.int64), np.zeros(1), f.copy())


def no_advice(n_actions: int) -> Advice:
    """The advice bundle of a learner without transfer (``H = 0``)."""
    empty, i1 = np.zeros((0, n_actions)), np.zeros(1, np.int64)
    return Advice(0, np.zeros(0), i1, empty, i1, 0, 0.0, LEVEL_PAPER, QUERY_OWN, empty, empty, 0,
                  False, HANDOVER_OFF)


def no_identification(n_actions: int) -> IdentInputs:
    """The identification bundle of the paper's lookup (``IDENT_NONE``)."""
    e1, e2 = np.zeros(0), np.zeros((0, n_actions))
    i0, i1 = np.zeros(0, np.int64), np.zeros(1, np.int64)
    return IdentInputs(IDENT_NONE, 0.0, 1.0, 1.0, 1.0, False, 0.0, 1, e2, e2, e1,
                       i1, e1, i0, e1, e1, i1, i0, e1, e2, e1, i0)


def no_identification_state() -> IdentState:
    """The identification state of a run that keeps none."""
    return IdentState(np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0))


def no_reuse() -> Reuse:
    """No policy reuse."""
    return Reuse(np.zeros(0, np.int64), 0.0, 1.0)
