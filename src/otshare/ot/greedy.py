"""Online greedy coupling, an upper bound of W_1 (thesis Algorithm 1)."""

from __future__ import annotations

import numpy as np

from ._checks import check_metric, check_pair, cost_matrix

__all__ = ["greedy_coupling"]


def greedy_coupling(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    metric: str = "euclidean",
) -> float:
    r"""Greedy online coupling cost, an upper bound of :math:`W_1` (thesis Algorithm 1).

    The samples of ``x`` arrive in order. Each sends its mass to the nearest ``y`` that still has
    capacity, as much as that capacity allows, then to the next nearest, until its mass is placed:

    .. math::
        c = \sum_{i} \sum_{k} w_{ik}\, d(x_i, y_{j_{ik}}),\qquad
        j_{ik} = \arg\min_{j:\, b_j > 0} d(x_i, y_j)

    The greedy plan is feasible, so :math:`c \ge W_1` (Dadashi et al., 2021); equality holds e.g.
    when each point's nearest free partner is its optimal one. No root is taken (order 1).

    Parameters
    ----------
    x : ndarray, shape (n, d)
        The arriving samples, in arrival order.
    y : ndarray, shape (m, d)
    a, b : ndarray, optional
        Weights; uniform when omitted.
    metric : {"euclidean", "sqeuclidean", "cityblock"}

    Returns
    -------
    float

    Examples
    --------
    >>> greedy_coupling([[0.0], [2.0]], [[1.0], [3.0]])  # W_1 is 1.0; greedy pairs 0-1, 2-3
    1.0

    References
    ----------
    .. [1] Dadashi, Hussenot, Geist, Pietquin, "Primal Wasserstein Imitation Learning", ICLR 2021.
    """
    xs, ys, aw, bw = check_pair(x, y, a, b)
    m = cost_matrix(xs, ys, check_metric(metric))
    capacity = bw.copy()
    order = np.argsort(m, axis=1, kind="stable")  # nearest-first candidates of every x_i
    eps = 1e-15
    total = 0.0
    for i in range(xs.shape[0]):
        mass = aw[i]
        for j in order[i]:
            if mass <= eps:
                break
            if capacity[j] <= eps:
                continue
            w = min(mass, capacity[j])
            total += w * m[i, j]
            mass -= w
            capacity[j] -= w
    return float(total)
