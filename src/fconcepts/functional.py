"""Functional points and the fuzzy distance (SPEC 3, 4; the paper's eq. 3, 6, 9, 10, 14, 15).

A state ``s`` of an agent maps to the fuzzy functional point ``Psi(s) = <Q_s, U_s>`` (eq. 3). For
clustering, points are normalised by ``L = ||Q_s||_2``: ``q = Q_s / L`` and ``u = U_s / L``
(eq. 6). A state is a point only when it has at least one visited action and ``L > 0``; the
others are left out and counted. Points can also be given directly as ``(q, u)`` arrays, taken as
they are (the paper's Example 5.1 gives unnormalised points).

The distance of eq. 9-10 (eq. 14-15 when one side is a concept's representative
``<Q_FC, U_FC>``) is

    d(f, f') = sqrt( sum_i ( |q_i - q'_i| / ((u_i + 1) (u'_i + 1)) )^2 ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fconcepts._kernels.distance import fuzzy_distance
from fconcepts.errors import InputError, require

# Magnitudes beyond this would overflow the squared distances or the eq. 11 weights w / delta.
MAX_MAGNITUDE = 1e100
# Below this magnitude the squares of eq. 6's norm lose precision (subnormal numbers).
_TINY_ROW = 1e-150

__all__ = [
    "MAX_MAGNITUDE",
    "FunctionalPoints",
    "distance",
    "distances_to",
    "points_from_arrays",
    "points_from_qtable",
]


@dataclass(frozen=True, eq=False)
class FunctionalPoints:
    """Functional points ready for clustering.

    Parameters
    ----------
    q : ndarray of shape (n_points, n_actions), float64
        Centres of the points (normalised action values for a Q-table).
    u : ndarray of shape (n_points, n_actions), float64
        Uncertainties of the points, ``u >= 0``.
    weights : ndarray of shape (n_points,), float64
        Mass of each point in eq. 11 and 12; 1 for a state.
    rows : ndarray of shape (n_points,), int64
        Row index of each point in the input (the state id for a Q-table), increasing.
    n_input : int
        Number of input rows.
    dropped : ndarray of shape (n_dropped,), int64
        Input rows left out (no visited action, or ``L == 0``).
    unit_weights : bool
        Whether every weight is 1 (then a concept's weight is its number of states).
    """

    q: np.ndarray
    u: np.ndarray
    weights: np.ndarray
    rows: np.ndarray
    n_input: int
    dropped: np.ndarray
    unit_weights: bool = True

    @property
    def n_points(self) -> int:
        """Number of points ``n``."""
        return int(self.q.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions ``m``."""
        return int(self.q.shape[1])

    @property
    def n_dropped(self) -> int:
        """Number of input rows left out."""
        return int(self.dropped.shape[0])


def _as_float_array(a: object, name: str) -> np.ndarray:
    """``a`` as a float64 array, or :class:`InputError` (never another exception).

    Complex input is refused rather than cast (the cast would drop the imaginary part), and so
    are integers beyond the float range.
    """
    try:
        raw = np.asarray(a)
        if raw.dtype.kind == "c":
            raise TypeError(f"complex values ({raw.dtype}) are not action values")
        return np.array(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{name} must be a numeric array, could not convert it: {exc}") from None


def _as_matrix(a: object, name: str) -> np.ndarray:
    arr = _as_float_array(a, name)
    require(arr.ndim == 2, f"{name} must be 2-d of shape (n_points, n_actions), got {arr.ndim}-d "
                           f"shape {arr.shape}")
    require(arr.shape[0] >= 1 and arr.shape[1] >= 1,
            f"{name} must have at least one row and one column, got shape {arr.shape}")
    return arr


def _first(mask: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _check_values(arr: np.ndarray, name: str, *, nonneg: bool) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        raise InputError(f"{name} must be finite: {int(bad.sum())} NaN/inf entries, first at "
                         f"index {_first(bad)}")
    if nonneg and (arr < 0).any():
        neg = arr < 0
        raise InputError(f"{name} must be >= 0: {int(neg.sum())} negative entries, first at "
                         f"index {_first(neg)}")
    big = np.abs(arr) > MAX_MAGNITUDE
    if big.any():
        raise InputError(f"{name} has entries beyond {MAX_MAGNITUDE:g} in magnitude (first at "
                         f"index {_first(big)}); rescale the points, distances would overflow")


def points_from_arrays(q: object, u: object, weights: object = None) -> FunctionalPoints:
    """Functional points given directly, taken as they are (not normalised; SPEC 3).

    Parameters
    ----------
    q : array_like of shape (n_points, n_actions)
        Point centres, finite.
    u : array_like of shape (n_points, n_actions)
        Point uncertainties, finite and ``>= 0``.
    weights : array_like of shape (n_points,), optional
        Positive finite masses (default 1 each). A point of weight ``w`` counts as ``w`` states in
        eq. 11 and 12, and a concept's weight is the sum of its points' weights.

    Returns
    -------
    FunctionalPoints
        With ``rows = arange(n_points)`` and nothing dropped.

    Raises
    ------
    InputError
        If shapes disagree or values are not finite, ``u < 0``, weights not positive, or a
        magnitude exceeds :data:`MAX_MAGNITUDE`.
    """
    qa = _as_matrix(q, "q")
    ua = _as_matrix(u, "u")
    require(qa.shape == ua.shape, f"q and u must have the same shape, got q {qa.shape} and "
                                  f"u {ua.shape}")
    _check_values(qa, "q", nonneg=False)
    _check_values(ua, "u", nonneg=True)
    n = qa.shape[0]
    if weights is None:
        w = np.ones(n)
        unit = True
    else:
        w = _as_float_array(weights, "weights")
        require(w.shape == (n,), f"weights must have shape ({n},) = (n_points,), got {w.shape}")
        require(bool(np.all(np.isfinite(w))), "weights must be finite")
        require(bool(np.all(w >= 1.0 / MAX_MAGNITUDE)) and bool(np.all(w <= MAX_MAGNITUDE)),
                f"weights must be positive, between {1 / MAX_MAGNITUDE:g} and {MAX_MAGNITUDE:g}")
        unit = bool(np.all(w == 1.0))
    return FunctionalPoints(q=qa, u=ua, weights=w, rows=np.arange(n, dtype=np.int64), n_input=n,
                            dropped=np.zeros(0, dtype=np.int64), unit_weights=unit)


def points_from_qtable(Q: object, U: object, C: object) -> FunctionalPoints:
    """Normalised functional points of a Q-table (eq. 3, 6; SPEC 3).

    ``L = ||Q_s||_2``, ``q = Q_s / L``, ``u = U_s / L``. A state is kept when some action has
    ``C(s, a) > 0`` and ``L > 0``; untried actions keep ``u = U0 / L`` (whatever ``U`` holds).

    Parameters
    ----------
    Q : array_like of shape (n_states, n_actions)
        Action values, finite.
    U : array_like of shape (n_states, n_actions)
        Uncertainties (eq. 5), finite and ``>= 0``.
    C : array_like of shape (n_states, n_actions)
        Visit counts, finite and ``>= 0``.

    Returns
    -------
    FunctionalPoints
        ``rows`` are the kept state ids; ``dropped`` the others.

    Raises
    ------
    InputError
        On mismatched shapes, non-finite values, negative ``U`` or ``C``, or no point left.
    """
    Qa, Ua, Ca = _as_matrix(Q, "Q"), _as_matrix(U, "U"), _as_matrix(C, "C")
    require(Qa.shape == Ua.shape == Ca.shape,
            f"Q, U and C must have the same shape (n_states, n_actions), got Q {Qa.shape}, "
            f"U {Ua.shape}, C {Ca.shape}")
    _check_values(Qa, "Q", nonneg=False)
    _check_values(Ua, "U", nonneg=True)
    _check_values(Ca, "C", nonneg=True)
    L = _row_norms(Qa)
    keep = np.any(Ca > 0, axis=1) & (L > 0)
    rows = np.flatnonzero(keep).astype(np.int64)
    require(rows.size > 0, "no functional point: every state has no visited action (C == 0) or "
                           "all-zero Q (L == 0); learn longer before clustering")
    Lk = L[rows, None]
    q = Qa[rows] / Lk
    with np.errstate(over="ignore"):  # U / L beyond the float range is refused just below
        u = Ua[rows] / Lk
    _check_values(u, "U / L", nonneg=True)
    return FunctionalPoints(q=q, u=u, weights=np.ones(rows.size), rows=rows,
                            n_input=int(Qa.shape[0]),
                            dropped=np.flatnonzero(~keep).astype(np.int64), unit_weights=True)


def _row_norms(Q: np.ndarray) -> np.ndarray:
    """``||Q_s||_2`` of every row, also for rows so small that ``Q_s ** 2`` underflows.

    The plain ``sqrt(sum(Q_s ** 2))`` is exact enough (and kept bit for bit) while the squares
    are normal numbers; rows whose largest entry is below ``_TINY_ROW`` are scaled by it
    first, so that a state with ``Q = 1e-200`` is a point (``L > 0``) with ``||q|| = 1``.
    """
    L = np.sqrt(np.sum(Q * Q, axis=1))
    big = np.max(np.abs(Q), axis=1)
    tiny = (big > 0) & (big < _TINY_ROW)
    if tiny.any():
        scaled = Q[tiny] / big[tiny, None]
        L[tiny] = big[tiny] * np.sqrt(np.sum(scaled * scaled, axis=1))
    return L


def _vector(a: object, name: str) -> np.ndarray:
    arr = _as_float_array(a, name)
    require(arr.ndim == 1 and arr.size >= 1, f"{name} must be a non-empty 1-d array, got shape "
                                             f"{arr.shape}")
    return arr


# Centres beyond this would make |q_i - q'_i| overflow (and inf / inf is NaN).
_MAX_CENTRE = 1e300


def _check_operands(*arrays: tuple[np.ndarray, str, bool]) -> None:
    """Finite operands, uncertainties >= 0, centres within :data:`_MAX_CENTRE`."""
    for arr, name, is_u in arrays:
        require(bool(np.all(np.isfinite(arr))), f"{name} must be finite (no NaN or infinity)")
        if is_u:
            require(bool(np.all(arr >= 0)), f"{name} must be >= 0 (an uncertainty)")
        else:
            require(bool(np.all(np.abs(arr) <= _MAX_CENTRE)),
                    f"{name} has entries beyond {_MAX_CENTRE:g} in magnitude; rescale it")


def distance(q1: object, u1: object, q2: object, u2: object) -> float:
    """Fuzzy distance of two points (eq. 9, 10), or of a concept and a point (eq. 14, 15).

    Wraps the kernel :func:`fconcepts._kernels.distance.fuzzy_distance`.

    Parameters
    ----------
    q1, u1 : array_like of shape (n_actions,)
        Centre and uncertainty of the first point (or a concept's ``Q_FC``, ``U_FC``).
    q2, u2 : array_like of shape (n_actions,)
        Centre and uncertainty of the second point.

    Returns
    -------
    float
        ``sqrt(sum_i (|q1_i - q2_i| / ((u1_i + 1)(u2_i + 1)))^2)``.
    """
    a, b, c, d = (_vector(x, n) for x, n in ((q1, "q1"), (u1, "u1"), (q2, "q2"), (u2, "u2")))
    require(a.shape == b.shape == c.shape == d.shape,
            f"q1, u1, q2, u2 must have one shape, got {a.shape}, {b.shape}, {c.shape}, {d.shape}")
    _check_operands((a, "q1", False), (b, "u1", True), (c, "q2", False), (d, "u2", True))
    return float(fuzzy_distance(a, b, c, d))


def distances_to(q: object, u: object, centers_q: object, centers_u: object) -> np.ndarray:
    """Distances from one point to many points or concepts (eq. 9-10, 14-15), vectorised.

    Parameters
    ----------
    q, u : array_like of shape (n_actions,)
        The point.
    centers_q, centers_u : array_like of shape (k, n_actions)
        The others (e.g. one level's ``Q_FC`` and ``U_FC``).

    Returns
    -------
    ndarray of shape (k,)
        ``d(point, other_j)`` for every ``j``; equal to :func:`distance` up to rounding.
    """
    qa, ua = _vector(q, "q"), _vector(u, "u")
    cq = _as_float_array(centers_q, "centers_q")
    cu = _as_float_array(centers_u, "centers_u")
    m = qa.shape[0]
    require(ua.shape == (m,), f"u must have shape ({m},) like q, got {ua.shape}")
    require(cq.ndim == 2 and cq.shape[1] == m and cu.shape == cq.shape,
            f"centers_q and centers_u must both have shape (k, {m}), got {cq.shape}, {cu.shape}")
    _check_operands((qa, "q", False), (ua, "u", True), (cq, "centers_q", False),
                    (cu, "centers_u", True))
    d = np.abs(cq - qa) / ((ua + 1.0) * (cu + 1.0))
    return np.sqrt(np.sum(d * d, axis=1))
