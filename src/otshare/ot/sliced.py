"""Sliced and max-sliced Wasserstein distances (thesis Algorithms 3 and 5).

Two code paths compute the same quantity:

* the **general path** (weighted sets of any sizes, Algorithm 3): each projection is a 1-D OT
  problem solved by quantile coupling, via POT's vectorised ``ot.lp.wasserstein_1d``;
* the **fast path** (equal sizes, uniform weights, Algorithm 5): sort both projected sets and match
  the i-th smallest to the i-th smallest. :func:`sliced_wasserstein_sorted` is that kernel on
  host NumPy; it is what training calls on this CPU (see ``otshare.ot.kernels`` for why, and for
  the JAX version used inside jitted code).
"""

from __future__ import annotations

import numpy as np
import ot

from ._checks import check_count, check_p, check_pair, check_positive

__all__ = [
    "random_directions",
    "sliced_wasserstein",
    "sliced_wasserstein_sorted",
    "max_sliced_wasserstein",
]


def random_directions(
    n_projections: int, d: int, seed: int | np.random.Generator | None = None, dtype=np.float64
) -> np.ndarray:
    """Directions drawn uniformly on the unit sphere :math:`S^{d-1}`, as columns of a (d, L) array.

    A standard normal vector divided by its norm is uniform on the sphere (Muller, 1959).

    >>> random_directions(3, 2, seed=0).shape
    (2, 3)
    """
    theta = gaussian_columns(check_count(n_projections, "n_projections"), d,
                             np.random.default_rng(seed), dtype)
    theta /= np.linalg.norm(theta, axis=0, keepdims=True)
    return theta.astype(dtype, copy=False)


def gaussian_columns(n: int, d: int, rng: np.random.Generator, dtype=np.float64) -> np.ndarray:
    """(d, n) standard normal draws: :func:`random_directions` before the normalisation.

    For callers that normalise later (the trainer's sliced rule divides each direction's result
    by its length instead). float32 is drawn directly in float32: on the training path drawing
    float64 normals and casting them took most of the sliced distance's time
    (benchmarks/ot_kernels.py).
    """
    draw_dtype = np.float32 if np.dtype(dtype) == np.float32 else np.float64
    return rng.standard_normal((d, n), dtype=draw_dtype)


def sliced_wasserstein_sorted(
    x: np.ndarray, y: np.ndarray, directions: np.ndarray, p: float = 1.0
) -> float:
    r"""Fast path of the sliced distance for two equal-size, uniformly weighted sets.

    .. math::
        SW_p = \Big(\frac{1}{L}\sum_{l=1}^{L} \frac{1}{n}\sum_{i=1}^{n}
        |(\theta_l^T x)_{(i)} - (\theta_l^T y)_{(i)}|^p\Big)^{1/p}

    where :math:`(\cdot)_{(i)}` is the i-th smallest value (thesis Algorithm 5). No input checks:
    this is the hot-path kernel; :func:`sliced_wasserstein` validates and then calls it.

    Parameters
    ----------
    x, y : ndarray, shape (n, d)
        Same ``n``; float32 is fine and fastest.
    directions : ndarray, shape (d, L)
        Unit columns, e.g. from :func:`random_directions`.
    p : float
        Order (root taken).
    """
    px = np.sort(x @ directions, axis=0)
    py = np.sort(y @ directions, axis=0)
    diff = np.abs(px - py)
    if p == 1:
        return float(diff.mean(dtype=np.float64))
    return float(np.mean(diff.astype(np.float64) ** p) ** (1.0 / p))


def _projected_costs(xs, ys, aw, bw, theta, p) -> np.ndarray:
    """W_p^p of every 1-D projection, shape (L,). Uses the fast path when it applies."""
    px, py = xs @ theta, ys @ theta
    uniform = (
        xs.shape[0] == ys.shape[0]
        and np.allclose(aw, aw[0], rtol=0, atol=1e-12)
        and np.allclose(bw, bw[0], rtol=0, atol=1e-12)
    )
    if uniform:
        return np.mean(np.abs(np.sort(px, axis=0) - np.sort(py, axis=0)) ** p, axis=0)
    return np.asarray(ot.lp.wasserstein_1d(px, py, aw, bw, p=p))


def sliced_wasserstein(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    n_projections: int = 50,
    p: float = 1.0,
    seed: int | np.random.Generator | None = None,
) -> float:
    r"""Monte-Carlo sliced Wasserstein distance :math:`SW_p` with directions uniform on the sphere.

    .. math::
        SW_p(a, b) = \Big(\mathbb{E}_{\theta \sim U(S^{d-1})}\,
        W_p^p(\theta_\# a, \theta_\# b)\Big)^{1/p}
        \approx \Big(\frac{1}{L}\sum_{l=1}^{L} W_p^p(\theta_{l\#} a, \theta_{l\#} b)\Big)^{1/p}

    Each projected problem is 1-D, solved exactly: by quantile coupling for weighted sets of any
    sizes (thesis Algorithm 3), by sort-and-match for equal sizes with uniform weights
    (Algorithm 5). The projection is Euclidean (:math:`\theta^T x`), so no ground metric is taken.
    The thesis's "SWD" is ``p=1`` (its Table 4.1 values match :math:`SW_1`, not the squared
    :math:`SW_2^2` that Algorithm 5 prints; see ``docs/ot.md``).

    Parameters
    ----------
    x : ndarray, shape (n, d)
    y : ndarray, shape (m, d)
    a : ndarray, shape (n,), optional
        Weights of ``x``; uniform when omitted.
    b : ndarray, shape (m,), optional
        Weights of ``y``; uniform when omitted.
    n_projections : int
        Number ``L`` of random directions.
    p : float
        Order, ``p >= 1`` (root taken).
    seed : int or numpy Generator, optional
        Seeds the directions; the same seed gives the same value.

    Returns
    -------
    float

    Examples
    --------
    In 1-D every direction is :math:`\pm 1`, so the sliced distance is the exact one:

    >>> sliced_wasserstein([[0.0], [1.0]], [[2.0], [3.0]], seed=0)
    2.0

    References
    ----------
    .. [1] Bonneel, Rabin, Peyre, Pfister, "Sliced and Radon Wasserstein barycenters of
       measures", J. Math. Imaging Vis. 51 (2015).
    """
    xs, ys, aw, bw = check_pair(x, y, a, b)
    p = check_p(p)
    theta = random_directions(n_projections, xs.shape[1], seed)
    costs = _projected_costs(xs, ys, aw, bw, theta, p)
    return float(max(np.mean(costs), 0.0) ** (1.0 / p))


def _direction_value_and_grad(xs, ys, aw, bw, theta, p) -> tuple[float, np.ndarray]:
    """W_p^p along one unit direction and its (sub)gradient in theta, for a fixed 1-D coupling."""
    px, py = xs @ theta, ys @ theta
    cost, plans = ot.lp.wasserstein_1d(
        px[:, None], py[:, None], aw, bw, p=p, return_plans="coo_tuple"
    )
    plan = plans[0]
    rows, cols, mass = np.asarray(plan.rows), np.asarray(plan.cols), np.asarray(plan.data)
    diff = xs[rows] - ys[cols]  # (k, d)
    s = diff @ theta
    coef = mass * p * np.abs(s) ** (p - 1) * np.sign(s)
    return float(np.asarray(cost).reshape(-1)[0]), coef @ diff


def max_sliced_wasserstein(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    p: float = 1.0,
    n_candidates: int = 64,
    n_iter: int = 200,
    step: float = 0.5,
    seed: int | np.random.Generator | None = None,
) -> float:
    r"""Max-sliced Wasserstein distance: the 1-D distance along the most separating direction.

    .. math::
        \max SW_p(a, b) = \max_{\theta \in S^{d-1}} W_p(\theta_\# a, \theta_\# b)

    (Deshpande et al., 2019). The direction is found by optimisation, not only by the maximum over
    random draws: the best of ``n_candidates`` random directions starts a Riemannian gradient
    ascent on the sphere. For a fixed 1-D coupling :math:`\pi` (from quantile matching),
    :math:`J(\theta) = \sum_k \pi_k |\theta^T(x_{i_k} - y_{j_k})|^p` has gradient
    :math:`\sum_k \pi_k p |s_k|^{p-1}\mathrm{sign}(s_k)(x_{i_k} - y_{j_k})`; its tangent part gives
    the step, the new direction is renormalised, and the step grows on success and halves on
    failure (so the value never decreases). The result is a lower bound of the true maximum that is
    at least the best random draw; it equals it in 1-D.

    Parameters
    ----------
    x : ndarray, shape (n, d)
    y : ndarray, shape (m, d)
    a, b : ndarray, optional
        Weights; uniform when omitted.
    p : float
        Order, ``p >= 1`` (root taken).
    n_candidates : int
        Random directions evaluated to choose the starting point.
    n_iter : int
        Maximum ascent steps.
    step : float
        Initial step length on the sphere (radians, roughly).
    seed : int or numpy Generator, optional

    Returns
    -------
    float

    Examples
    --------
    Translation by ``t`` gives ``|t|``, found along ``t / |t|``:

    >>> rng = np.random.default_rng(0); x = rng.normal(size=(64, 3))
    >>> round(max_sliced_wasserstein(x, x + [3.0, 4.0, 0.0], seed=0), 4)
    5.0

    References
    ----------
    .. [1] Deshpande et al., "Max-Sliced Wasserstein Distance and its use for GANs", CVPR 2019.
    """
    xs, ys, aw, bw = check_pair(x, y, a, b)
    p = check_p(p)
    n_iter = check_count(n_iter, "n_iter", minimum=0)
    step = check_positive(step, "step")
    cand = random_directions(n_candidates, xs.shape[1], seed)
    costs = _projected_costs(xs, ys, aw, bw, cand, p)
    theta = cand[:, int(np.argmax(costs))]
    best, grad = _direction_value_and_grad(xs, ys, aw, bw, theta, p)
    for _ in range(n_iter):
        tangent = grad - (grad @ theta) * theta
        norm = np.linalg.norm(tangent)
        if norm < 1e-12 or step < 1e-8:
            break
        trial = theta + step * tangent / norm
        trial /= np.linalg.norm(trial)
        value, trial_grad = _direction_value_and_grad(xs, ys, aw, bw, trial, p)
        if value > best:
            theta, best, grad, step = trial, value, trial_grad, step * 1.5
        else:
            step *= 0.5
    return float(max(best, 0.0) ** (1.0 / p))
