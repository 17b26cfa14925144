"""Sinkhorn distance (thesis Algorithm 4) and the debiased Sinkhorn divergence."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import (
    check_count,
    check_metric,
    check_p,
    check_pair,
    check_positive,
    cost_matrix,
)
from .kernels import sinkhorn_log_jax
from .result import OTResult, marginal_error

__all__ = ["sinkhorn", "sinkhorn_divergence"]


def _solve(xs, ys, aw, bw, reg, metric, p, tol, max_iter):
    """Run the log-domain kernel in float64 on the points of positive weight; full-size plan back."""
    keep_a, keep_b = aw > 0, bw > 0
    m_full = cost_matrix(xs, ys, metric, p)
    m = m_full[np.ix_(keep_a, keep_b)]
    with jax.enable_x64(True):
        out = sinkhorn_log_jax(
            jnp.asarray(m, jnp.float64),
            jnp.log(jnp.asarray(aw[keep_a], jnp.float64)),
            jnp.log(jnp.asarray(bw[keep_b], jnp.float64)),
            reg,
            tol,
            max_iter,
        )
        plan_small = np.asarray(out.plan)
        iterations, error = int(out.iterations), float(out.error)
    plan = np.zeros_like(m_full)
    plan[np.ix_(keep_a, keep_b)] = plan_small
    return plan, m_full, iterations, error


def sinkhorn(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    reg: float = 1.0,
    metric: str = "euclidean",
    p: float = 1.0,
    tol: float = 1e-9,
    max_iter: int = 100_000,
) -> OTResult:
    r"""Sinkhorn distance: the transport cost of the entropic plan (thesis Algorithm 4).

    .. math::
        P^\varepsilon = \arg\min_{P \in \Pi(a, b)} \langle P, M\rangle - \varepsilon H(P),
        \qquad \text{value} = \langle P^\varepsilon, M \rangle, \qquad M_{ij} = d(x_i, y_j)^p

    so that :math:`P^\varepsilon = \mathrm{diag}(u) K \mathrm{diag}(v)` with
    :math:`K = e^{-M/\varepsilon}`: ``reg`` is the thesis's :math:`\lambda` (Table 4.1 is reproduced
    with this convention). No root is taken. The value is *not* the regularised objective (see
    :func:`sinkhorn_divergence` for that); it tends to :math:`W_p^p` as ``reg -> 0`` and to
    :math:`\sum_{ij} a_i b_j M_{ij}` as ``reg -> inf``, and it is > 0 for identical inputs.

    Computed in the log domain (float64, :func:`otshare.ot.kernels.sinkhorn_log_jax`), so it is
    finite for every ``reg > 0``; at small ``reg`` it needs many iterations. A warning tells when the
    iteration cap was reached before the marginal error fell below ``tol``.

    Parameters
    ----------
    x : ndarray, shape (n, d)
    y : ndarray, shape (m, d)
    a, b : ndarray, optional
        Weights; uniform when omitted.
    reg : float
        Entropic regularisation :math:`\varepsilon > 0`.
    metric : {"euclidean", "sqeuclidean", "cityblock"}
    p : float
        Power of the ground metric in ``M``.
    tol : float
        Stop when the row-marginal L1 error is below ``tol`` (columns are exact after each sweep).
    max_iter : int

    Returns
    -------
    OTResult
        ``value`` and ``cost`` are :math:`\langle P, M\rangle`; ``iterations``, ``converged``.

    Examples
    --------
    >>> r = sinkhorn([[0.0], [1.0]], [[0.0], [1.0]], reg=0.01)
    >>> r.converged, round(r.value, 6)
    (True, 0.0)

    References
    ----------
    .. [1] Cuturi, "Sinkhorn distances: lightspeed computation of optimal transport", NeurIPS 2013.
    .. [2] Peyre and Cuturi, "Computational Optimal Transport", 2019, Sec. 4.4 (log-domain).
    """
    xs, ys, aw, bw = check_pair(x, y, a, b)
    reg = check_positive(reg, "reg")
    tol = check_positive(tol, "tol")
    max_iter = check_count(max_iter, "max_iter")
    p = check_p(p)
    plan, m, iterations, error = _solve(xs, ys, aw, bw, reg, check_metric(metric), p, tol, max_iter)
    converged = error <= tol
    if not converged:
        warnings.warn(
            f"Sinkhorn did not converge in {iterations} iterations (marginal error {error:.2e} > "
            f"tol {tol:.1e}); increase max_iter or reg, or loosen tol",
            RuntimeWarning,
            stacklevel=2,
        )
    cost = float(np.sum(plan * m))
    return OTResult(cost, plan, cost, iterations, converged, marginal_error(plan, aw, bw))


def _entropic_loss(xs, ys, aw, bw, reg, metric, p, tol, max_iter) -> float:
    r""":math:`\langle P, M\rangle + \varepsilon\,\mathrm{KL}(P \| a b^T)` at the entropic plan."""
    plan, m, _, _ = _solve(xs, ys, aw, bw, reg, metric, p, tol, max_iter)
    pos = plan > 0
    outer = np.outer(aw, bw)
    kl = float(np.sum(plan[pos] * (np.log(plan[pos]) - np.log(outer[pos]))))
    return float(np.sum(plan * m)) + reg * kl


def sinkhorn_divergence(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    reg: float = 1.0,
    metric: str = "euclidean",
    p: float = 1.0,
    tol: float = 1e-9,
    max_iter: int = 100_000,
) -> float:
    r"""Debiased Sinkhorn divergence (Genevay et al. 2018; Feydy et al. 2019).

    .. math::
        S_\varepsilon(a, b) = W_\varepsilon(a, b) - \tfrac12 W_\varepsilon(a, a)
        - \tfrac12 W_\varepsilon(b, b),
        \quad W_\varepsilon = \min_{P \in \Pi(a,b)} \langle P, M\rangle + \varepsilon\,\mathrm{KL}(P\|ab^T)

    It is 0 for identical inputs, non-negative, and interpolates between :math:`W_p^p`
    (``reg -> 0``) and an MMD (``reg -> inf``). Parameters as in :func:`sinkhorn`.

    Examples
    --------
    >>> round(sinkhorn_divergence([[0.0], [1.0]], [[0.0], [1.0]]), 9)
    0.0
    """
    xs, ys, aw, bw = check_pair(x, y, a, b)
    args = (
        check_positive(reg, "reg"),
        check_metric(metric),
        check_p(p),
        check_positive(tol, "tol"),
        check_count(max_iter, "max_iter"),
    )
    w_xy = _entropic_loss(xs, ys, aw, bw, *args)
    w_xx = _entropic_loss(xs, xs, aw, aw, *args)
    w_yy = _entropic_loss(ys, ys, bw, bw, *args)
    return float(max(w_xy - 0.5 * (w_xx + w_yy), 0.0))
