"""Functional concepts by sequential clustering: BSAS and MBSAS (SPEC 5; eq. 7, 9-13).

:class:`BSAS` clusters fuzzy functional points in the scikit-learn manner. Each cluster is a
functional concept with the representative ``<Q_FC, U_FC>``: the centre of eq. 11 (inverse-
uncertainty weighted mean, ``delta = 1e-9`` on every ``u``) and the spread of eq. 12, kept exact
after every assignment. The heavy lifting is the kernel :func:`fconcepts._kernels.clustering.bsas`.

Examples
--------
>>> import numpy as np
>>> from fconcepts.clustering import BSAS
>>> q = np.array([[1.0, 0.0], [0.9, 0.1], [0.0, 1.0]])
>>> BSAS(eps=0.3).fit(q, np.zeros_like(q)).labels_
array([0, 0, 1])
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from fconcepts._kernels import clustering as _k
from fconcepts.errors import InputError, require
from fconcepts.functional import FunctionalPoints, points_from_arrays

Algorithm = Literal["bsas", "mbsas"]
Order = Literal["given", "shuffle"]
ConceptUncertainty = Literal["spread", "spread+centre"]

ALGORITHMS = ("bsas", "mbsas")
ORDERS = ("given", "shuffle")
CONCEPT_UNCERTAINTIES = ("spread", "spread+centre")
DELTA = _k.DELTA

_FITTED = ("labels_", "centers_q_", "centers_u_", "n_clusters_", "order_")

__all__ = ["ALGORITHMS", "BSAS", "CONCEPT_UNCERTAINTIES", "DELTA", "ORDERS", "NotFittedError",
           "check_options", "cluster_points"]


class NotFittedError(InputError, AttributeError):
    """A clusterer's learned attribute was read before :meth:`BSAS.fit`."""


def check_options(*, algorithm: str, order: str, seed: int | None, max_clusters: int | None,
                  concept_uncertainty: str) -> None:
    """Validate the clustering options shared by :class:`BSAS` and the hierarchy.

    Raises
    ------
    InputError
        Naming the bad option and its allowed values.
    """
    require(algorithm in ALGORITHMS,
            f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    require(order in ORDERS, f"order must be one of {', '.join(ORDERS)}, got {order!r}")
    require(concept_uncertainty in CONCEPT_UNCERTAINTIES,
            f"concept_uncertainty must be one of {', '.join(CONCEPT_UNCERTAINTIES)}, got "
            f"{concept_uncertainty!r}")
    require(seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
                             and seed >= 0),
            f"seed must be a non-negative integer or None, got {seed!r}")
    require(max_clusters is None or (isinstance(max_clusters, (int, np.integer))
                                     and not isinstance(max_clusters, bool) and max_clusters >= 1),
            f"max_clusters must be a positive integer or None, got {max_clusters!r}")


def check_eps(eps: object, name: str = "eps") -> float:
    """``eps`` as a positive finite float, or :class:`InputError`."""
    try:
        val = float(eps)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a positive number, got {eps!r}") from exc
    require(np.isfinite(val) and val > 0, f"{name} must be a positive finite number, got {eps!r}")
    return val


def cluster_points(q: np.ndarray, u: np.ndarray, w: np.ndarray, order: np.ndarray, *, eps: float,
                   algorithm: str = "bsas", max_clusters: int | None = None,
                   concept_uncertainty: str = "spread"
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the BSAS/MBSAS kernel on already validated arrays.

    Parameters
    ----------
    q, u : ndarray of shape (n, m), float64
        Point centres and uncertainties.
    w : ndarray of shape (n,), float64
        Point weights.
    order : ndarray of shape (n,), int64
        Presentation order, a permutation of ``0..n-1``.
    eps : float
        Threshold of eq. 7 / 13.
    algorithm, max_clusters, concept_uncertainty
        As in :class:`BSAS`.

    Returns
    -------
    labels : ndarray of shape (n,), int64
    centers_q, centers_u : ndarray of shape (k, m), float64
    """
    n = q.shape[0]
    cap = n if max_clusters is None else min(int(max_clusters), n)
    return _k.bsas(np.ascontiguousarray(q, dtype=np.float64),
                   np.ascontiguousarray(u, dtype=np.float64),
                   np.ascontiguousarray(w, dtype=np.float64),
                   np.ascontiguousarray(order, dtype=np.int64), float(eps), cap,
                   algorithm == "mbsas", concept_uncertainty == "spread+centre", DELTA,
                   _k.BIG, _k.BAND)


class BSAS:
    """Basic Sequential Algorithmic Scheme with fuzzy representatives (SPEC 5).

    Points are presented in order (input order, or a seeded shuffle). Each goes to its nearest
    cluster (eq. 9, 10 against the representative ``<Q_FC, U_FC>``; ties: lowest index) unless
    that distance exceeds ``eps`` and fewer than ``max_clusters`` exist, when it opens a cluster.
    After each assignment the representative is updated: centre by eq. 11 (a single member's
    ``q`` exactly), uncertainty by eq. 12 from all members (0 for a single member).

    Parameters
    ----------
    eps : float
        Threshold ``eps > 0`` (eq. 7, 13).
    algorithm : {"bsas", "mbsas"}
        ``"mbsas"``: the two-pass modified BSAS (pass 1 opens clusters, each represented by its
        founder; pass 2 assigns the other points in order, updating representatives). See
        :func:`fconcepts._kernels.clustering.bsas`.
    order : {"given", "shuffle"}
        Presentation order; ``"shuffle"`` uses ``np.random.default_rng(seed).permutation(n)``.
    seed : int, optional
        Seed of the shuffle (ignored for ``order="given"``).
    max_clusters : int, optional
        Cluster cap (``q`` in Theodoridis & Koutroumbas); none by default.
    concept_uncertainty : {"spread", "spread+centre"}
        ``U_FC`` is the eq. 12 spread, or that plus the eq. 11 centre's uncertainty
        ``1 / sum_x w_x / (u_x,i + delta)`` (SPEC 6). It enters every distance during clustering.

    Attributes
    ----------
    labels_ : ndarray of shape (n_points,), int64
        Cluster of each point, numbered in opening order.
    centers_q_, centers_u_ : ndarray of shape (n_clusters, n_actions)
        ``Q_FC`` and ``U_FC``.
    n_clusters_ : int
        Number of clusters.
    order_ : ndarray of shape (n_points,), int64
        The presentation order used.
    """

    def __init__(self, *, eps: float, algorithm: Algorithm = "bsas", order: Order = "given",
                 seed: int | None = None, max_clusters: int | None = None,
                 concept_uncertainty: ConceptUncertainty = "spread") -> None:
        self.eps = eps
        self.algorithm = algorithm
        self.order = order
        self.seed = seed
        self.max_clusters = max_clusters
        self.concept_uncertainty = concept_uncertainty

    def __getattr__(self, name: str):
        if name in _FITTED:
            raise NotFittedError(f"this BSAS is not fitted yet: call fit(q, u) before reading "
                                 f"{name}")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __repr__(self) -> str:
        return (f"BSAS(eps={self.eps!r}, algorithm={self.algorithm!r}, order={self.order!r}, "
                f"seed={self.seed!r}, max_clusters={self.max_clusters!r}, "
                f"concept_uncertainty={self.concept_uncertainty!r})")

    def fit(self, q: object, u: object | None = None, weights: object = None) -> BSAS:
        """Cluster the points.

        Parameters
        ----------
        q : array_like of shape (n_points, n_actions) or FunctionalPoints
            Point centres, taken as given; or points from :mod:`fconcepts.functional` (then
            ``u`` and ``weights`` must be omitted).
        u : array_like of shape (n_points, n_actions)
            Point uncertainties, ``>= 0``.
        weights : array_like of shape (n_points,), optional
            Point masses in eq. 11, 12 (default 1).

        Returns
        -------
        BSAS
            ``self``, fitted.
        """
        eps = check_eps(self.eps)
        check_options(algorithm=self.algorithm, order=self.order, seed=self.seed,
                      max_clusters=self.max_clusters,
                      concept_uncertainty=self.concept_uncertainty)
        if isinstance(q, FunctionalPoints):
            require(u is None and weights is None,
                    "pass either FunctionalPoints alone or the arrays q, u (and weights)")
            pts = q
        else:
            require(u is not None, "u is required: fit(q, u[, weights])")
            pts = points_from_arrays(q, u, weights)
        n = pts.n_points
        if self.order == "shuffle":
            order = np.random.default_rng(self.seed).permutation(n).astype(np.int64)
        else:
            order = np.arange(n, dtype=np.int64)
        labels, cq, cu = cluster_points(pts.q, pts.u, pts.weights, order, eps=eps,
                                        algorithm=self.algorithm,
                                        max_clusters=self.max_clusters,
                                        concept_uncertainty=self.concept_uncertainty)
        self.labels_ = labels
        self.centers_q_ = cq
        self.centers_u_ = cu
        self.n_clusters_ = int(cq.shape[0])
        self.order_ = order
        return self
