"""JAX kernels of the OT distances, jittable, for use inside training steps and on GPU.

Where each kernel should run is a measured choice (``benchmarks/ot_kernels.py``):

* **Sliced distance.** XLA's CPU sort is slow at training sizes (sorting 50 rows of 256 floats
  inside ``jax.jit`` took ~1.8 ms on the 2-core development machine, NumPy ~0.03 ms), so on CPU the
  training path computes the sliced distance on host with
  the sort-and-match kernel of :mod:`otshare.sharing` (the same as
  :func:`otshare.ot.sliced_wasserstein_sorted`), where the replay batches already are (they are
  sampled from host NumPy buffers), and passes the resulting weight into the jitted update. For a
  GPU, where sort is fast, :func:`sliced_wasserstein_jax` is the version to run inside the jitted
  step; :func:`sliced_backend` says which suits the default device. The trainer does not switch
  on it yet (it always uses the host kernel): no GPU was available to measure the alternative.
* **Sinkhorn.** :func:`sinkhorn_log_jax` is a log-domain Sinkhorn loop (``lax.while_loop``) that XLA
  fuses well on CPU and GPU; the user-facing :func:`otshare.ot.sinkhorn` runs the same kernel in
  float64.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp

from otshare.errors import UserError

__all__ = [
    "SinkhornOutput",
    "cost_matrix_jax",
    "sinkhorn_log_jax",
    "sinkhorn_distance_jax",
    "sliced_wasserstein_jax",
    "sliced_backend",
]


def sliced_wasserstein_jax(
    x: jax.Array, y: jax.Array, directions: jax.Array, p: float = 1.0
) -> jax.Array:
    r"""Sort-and-match sliced distance of two equal-size uniform sets (thesis Algorithm 5).

    .. math::
        SW_p = \Big(\frac{1}{L n}\sum_{l, i} |(\theta_l^T x)_{(i)} - (\theta_l^T y)_{(i)}|^p\Big)^{1/p}

    Same quantity as :func:`otshare.ot.sliced_wasserstein_sorted`; jittable and differentiable.

    Parameters
    ----------
    x, y : Array, shape (n, d)
    directions : Array, shape (d, L)
        Unit columns.
    p : float
        Order (static under jit if it changes between calls).
    """
    px = jnp.sort(x @ directions, axis=0)
    py = jnp.sort(y @ directions, axis=0)
    cost = jnp.mean(jnp.abs(px - py) ** p)
    return cost ** (1.0 / p)


def sliced_backend() -> str:
    """``"jax"`` where the default JAX device is an accelerator, else ``"numpy"`` (host kernel)."""
    return "numpy" if jax.default_backend() == "cpu" else "jax"


def cost_matrix_jax(x: jax.Array, y: jax.Array, metric: str = "euclidean", p: float = 1.0):
    """Ground cost ``d(x_i, y_j) ** p`` in JAX for ``euclidean``, ``sqeuclidean`` or ``cityblock``."""
    if metric == "cityblock":
        m = jnp.sum(jnp.abs(x[:, None, :] - y[None, :, :]), axis=-1)
    else:
        sq = (
            jnp.sum(x * x, axis=1)[:, None]
            + jnp.sum(y * y, axis=1)[None, :]
            - 2.0 * (x @ y.T)
        )
        sq = jnp.maximum(sq, 0.0)
        if metric == "sqeuclidean":
            m = sq
        elif metric == "euclidean":
            m = jnp.sqrt(sq)
        else:
            raise UserError(f"metric must be euclidean, sqeuclidean or cityblock; got {metric!r}")
    return m if p == 1 else m**p


class SinkhornOutput(NamedTuple):
    """What :func:`sinkhorn_log_jax` returns (all JAX arrays)."""

    value: jax.Array  # <P, M>, the thesis's Sinkhorn distance
    plan: jax.Array  # (n, m) entropic plan P
    f: jax.Array  # (n,) dual potential
    g: jax.Array  # (m,) dual potential
    iterations: jax.Array  # int32
    error: jax.Array  # L1 row-marginal error ||P 1 - a||_1 at exit (columns are exact)


class _LoopState(NamedTuple):
    f: jax.Array  # potentials of the current pair (g = update_g(f): columns exact)
    g: jax.Array
    f_next: jax.Array  # update_f(g), which gives the pair's row error for free
    error: jax.Array
    it: jax.Array


@partial(jax.jit, static_argnames=("max_iter",))
def sinkhorn_log_jax(
    cost: jax.Array,
    log_a: jax.Array,
    log_b: jax.Array,
    reg: float | jax.Array,
    tol: float | jax.Array = 1e-6,
    max_iter: int = 1000,
) -> SinkhornOutput:
    r"""Log-domain Sinkhorn iterations for the entropic plan with kernel :math:`K = e^{-M/\varepsilon}`.

    The plan is :math:`P_{ij} = \exp((f_i + g_j - M_{ij})/\varepsilon)`, and the potentials are
    updated in turn so that its rows, then its columns, match the marginals:

    .. math::
        f_i \leftarrow \varepsilon \log a_i - \varepsilon\,\mathrm{LSE}_j\big((g_j - M_{ij})/\varepsilon\big),
        \qquad
        g_j \leftarrow \varepsilon \log b_j - \varepsilon\,\mathrm{LSE}_i\big((f_i - M_{ij})/\varepsilon\big)

    which is Algorithm 4 (:math:`u = a / K v`, :math:`v = b / K^T u`) with
    :math:`u = e^{f/\varepsilon}`, :math:`v = e^{g/\varepsilon}`, computed with log-sum-exp so that
    no entry of ``K`` underflows: it stays finite for any ``reg > 0`` (the thesis's direct scaling
    gave NaN at ``reg = 0.1``). Stops when :math:`\|P1 - a\|_1 \le` ``tol`` or after ``max_iter``
    iterations (at least one). The row error of a pair is read off the next half-step
    (:math:`P1 = a\, e^{(f - f')/\varepsilon}` with :math:`f'` the next ``f``), so an iteration
    costs two log-sum-exps, not three.

    Parameters
    ----------
    cost : Array, shape (n, m)
        Ground cost ``M``.
    log_a : Array, shape (n,)
        Log weights (all finite: drop zero-weight points first).
    log_b : Array, shape (m,)
    reg : float
        Entropic regularisation :math:`\varepsilon > 0` (the thesis's :math:`\lambda`).
    tol : float
        Stopping threshold on the row-marginal L1 error.
    max_iter : int
        Iteration cap (static).
    """
    reg = jnp.asarray(reg, cost.dtype)
    tol = jnp.asarray(tol, cost.dtype)
    neg_cost = -cost / reg  # log K, computed once

    def update_f(g):
        return reg * log_a - reg * logsumexp(g[None, :] / reg + neg_cost, axis=1)

    def update_g(f):
        return reg * log_b - reg * logsumexp(f[:, None] / reg + neg_cost, axis=0)

    def row_error(f, f_next):
        # Rows of P(f, g) are a * exp((f - f_next) / reg) with f_next = update_f(g): the error of a
        # pair comes free with the next half-step, so an iteration costs two log-sum-exps, not three.
        return jnp.sum(jnp.exp(log_a) * jnp.abs(jnp.expm1((f - f_next) / reg)))

    def cond(s: _LoopState):
        return (s.it < max_iter) & (s.error > tol)

    def body(s: _LoopState):
        g = update_g(s.f_next)
        f_next = update_f(g)
        return _LoopState(s.f_next, g, f_next, row_error(s.f_next, f_next), s.it + 1)

    f1 = update_f(jnp.zeros_like(log_b))
    g1 = update_g(f1)
    f2 = update_f(g1)
    init = _LoopState(f1, g1, f2, row_error(f1, f2), jnp.int32(1))
    s = jax.lax.while_loop(cond, body, init)
    plan = jnp.exp((s.f[:, None] + s.g[None, :]) / reg + neg_cost)
    return SinkhornOutput(jnp.sum(plan * cost), plan, s.f, s.g, s.it, s.error)


@partial(jax.jit, static_argnames=("metric", "max_iter"))
def sinkhorn_distance_jax(
    x: jax.Array,
    y: jax.Array,
    reg: float | jax.Array,
    metric: str = "euclidean",
    tol: float | jax.Array = 1e-6,
    max_iter: int = 1000,
) -> jax.Array:
    """Sinkhorn distance ``<P, M>`` of two uniformly weighted sets, for use inside training steps."""
    cost = cost_matrix_jax(x, y, metric)
    n, m = x.shape[0], y.shape[0]
    log_a = jnp.full((n,), -jnp.log(n), cost.dtype)
    log_b = jnp.full((m,), -jnp.log(m), cost.dtype)
    return sinkhorn_log_jax(cost, log_a, log_b, reg, tol, max_iter).value
