"""Exact Wasserstein distance by linear programming (POT's network simplex)."""

from __future__ import annotations

import warnings

import numpy as np
import ot

from ._checks import check_count, check_metric, check_p, check_pair, cost_matrix
from .result import OTResult, marginal_error

__all__ = ["wasserstein", "exact_transport"]


def exact_transport(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    p: float = 1.0,
    metric: str = "euclidean",
    max_iter: int = 1_000_000,
) -> OTResult:
    r"""Solve the exact OT problem between two weighted sample sets and return the plan.

    .. math::
        P^\star = \arg\min_{P \in \Pi(a, b)} \sum_{ij} P_{ij}\, d(x_i, y_j)^p,
        \qquad W_p = \Big(\sum_{ij} P^\star_{ij}\, d(x_i, y_j)^p\Big)^{1/p}

    with :math:`\Pi(a, b) = \{P \ge 0 : P 1 = a, P^T 1 = b\}` (thesis Sec. 3.1.1, Eq. 3.3).

    Parameters
    ----------
    x : ndarray, shape (n, d)
    y : ndarray, shape (m, d)
    a : ndarray, shape (n,), optional
        Weights of ``x`` (non-negative, sum 1); uniform when omitted.
    b : ndarray, shape (m,), optional
        Weights of ``y``; uniform when omitted.
    p : float
        Order of the distance, ``p >= 1``; the root ``1/p`` is taken.
    metric : {"euclidean", "sqeuclidean", "cityblock"}
        Ground metric ``d``.
    max_iter : int
        Network-simplex iteration cap (POT's ``numItermax``).

    Returns
    -------
    OTResult
        ``value`` is ``W_p``, ``cost`` is ``W_p ** p``, ``plan`` the optimal plan.

    Examples
    --------
    >>> r = exact_transport([[0.0], [1.0]], [[1.0], [2.0]])
    >>> round(r.value, 6), r.plan.shape
    (1.0, (2, 2))

    References
    ----------
    .. [1] Bonneel et al., "Displacement interpolation using Lagrangian mass transport", 2011
       (the network simplex solver behind ``ot.emd``).
    """
    xs, ys, aw, bw = check_pair(x, y, a, b)
    p = check_p(p)
    max_iter = check_count(max_iter, "max_iter")
    m = cost_matrix(xs, ys, check_metric(metric), p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # POT warns on iteration cap; we report it in `converged`
        plan, log = ot.emd(aw, bw, m, numItermax=max_iter, log=True)
    converged = int(log.get("result_code", 1)) == 1
    if not converged:
        warnings.warn(
            f"exact OT stopped before optimality ({log.get('warning')}); increase max_iter",
            RuntimeWarning,
            stacklevel=2,
        )
    cost = max(float(np.sum(plan * m)), 0.0)
    return OTResult(
        value=cost ** (1.0 / p),
        plan=plan,
        cost=cost,
        iterations=-1,  # POT does not report network-simplex pivots
        converged=converged,
        marginal_error=marginal_error(plan, aw, bw),
    )


def wasserstein(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    p: float = 1.0,
    metric: str = "euclidean",
) -> float:
    r"""Exact Wasserstein distance :math:`W_p` between two weighted sample sets.

    .. math::
        W_p(a, b) = \Big(\min_{P \in \Pi(a, b)} \sum_{ij} P_{ij}\, d(x_i, y_j)^p\Big)^{1/p}

    Solved exactly by POT's network simplex (``ot.emd``); :func:`exact_transport` returns the plan
    too. The thesis's "WD" (Tables 4.1 and 4.4) is ``p=1`` with ``metric="cityblock"`` on cell
    coordinates.

    Parameters
    ----------
    x : ndarray, shape (n, d)
    y : ndarray, shape (m, d)
    a : ndarray, shape (n,), optional
        Weights of ``x``; uniform when omitted.
    b : ndarray, shape (m,), optional
        Weights of ``y``; uniform when omitted.
    p : float
        Order, ``p >= 1`` (root taken).
    metric : {"euclidean", "sqeuclidean", "cityblock"}

    Returns
    -------
    float

    Examples
    --------
    >>> wasserstein([[0.0, 0.0]], [[3.0, 4.0]])
    5.0
    >>> wasserstein([[0.0, 0.0]], [[3.0, 4.0]], metric="cityblock")
    7.0
    """
    return exact_transport(x, y, a, b, p=p, metric=metric).value
