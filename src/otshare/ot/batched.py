r"""Batched distances: :math:`D(\text{own}, \text{own\_second})` and :math:`D(\text{own},
\text{shared})` for ``P`` pairs of batches at once, as the ``ot`` sharing rule takes them.

Every function takes three (P, B, F) arrays (the receivers' own batches, second own batches and
shared batches) and returns ``(d_self, d_share)``, two (P,) float64 arrays. The sliced one takes
its directions from the caller (as POT's ``projections`` argument), so that one set of directions
serves every pair and both distances of a pair, and a caller can draw them as it likes
(``otshare.sharing.ot`` draws them fresh each round or from a pool). No input checks: these are
the training path's kernels; each equals, pair by pair, the checked library function of this
package or POT with the same settings (tests/ot/test_batched.py); the max-sliced search runs
20 iterations, where :func:`otshare.ot.max_sliced_wasserstein` defaults to more.
"""

from __future__ import annotations

import numpy as np

__all__ = ["batch_exact", "batch_max_sliced", "batch_sinkhorn", "batch_sliced", "batch_sliced_jax",
           "per_pair", "sort_last"]


def batch_sliced(own: np.ndarray, own_second: np.ndarray, shared: np.ndarray,
                 directions: np.ndarray, norms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""SW_1 by sort and match (thesis Algorithm 5) of every pair along the same directions.

    .. math::
        SW_1(x, y) = \frac{1}{L}\sum_{l=1}^{L} \frac{1}{|g_l|}\,\frac{1}{B}\sum_{i=1}^{B}
        |(g_l^T x)_{(i)} - (g_l^T y)_{(i)}|

    with :math:`g_l` the columns of ``directions`` and :math:`|g_l|` their lengths ``norms``:
    SW_1 along :math:`g_l` is :math:`|g_l|` times SW_1 along :math:`g_l / |g_l|`, so a caller
    may pass unnormalised Gaussian columns and their norms (L divisions instead of a pass over
    the (F, L) matrix), or unit vectors and ones. Each pair's own batch is projected and sorted
    once for both of its distances; the 3P batches are projected straight into one (3PB, L)
    array, sorted along contiguous rows (sorting a strided view was 2.5x slower), and the
    absolute differences summed in float32 (pairwise), then averaged in float64.

    Parameters
    ----------
    own, own_second, shared : float32 arrays, shape (P, B, F)
    directions : float32 array, shape (F, L)
    norms : array, shape (L,)
        The length of each column of ``directions``.

    Returns
    -------
    d_self, d_share : float64 arrays, shape (P,)
        :func:`otshare.ot.sliced_wasserstein_sorted` of (own, own_second) and (own, shared)
        with the normalised directions, up to float32 rounding.
    """
    p, b, f = own.shape
    proj = np.empty((3, p * b, directions.shape[1]), np.float32)
    for i, x in enumerate((own, own_second, shared)):
        np.matmul(x.reshape(p * b, f), directions, out=proj[i])
    s = np.ascontiguousarray(proj.reshape(3 * p * b, -1).T).reshape(-1, 3, p, b)  # (L, 3, P, B)
    s.sort(axis=-1)
    diff = s[:, 1:] - s[:, :1]  # (L, 2, P, B): own_second and shared minus own
    np.abs(diff, out=diff)
    per_direction = diff.sum(axis=-1).astype(np.float64)  # (L, 2, P)
    d = (per_direction / norms[:, None, None]).mean(axis=0) / b  # (2, P)
    return d[0], d[1]


def batch_sliced_jax(own, own_second, shared, directions, norms):
    """:func:`batch_sliced` in JAX, jittable and vmap-able: the same SW_1 of every pair along
    the columns of ``directions`` (F, L), divided by their lengths ``norms`` (L,). The
    projections are taken at full float32 precision (no reduced-precision matmul on GPUs).

    Returns ``(d_self, d_share)``, two float32 (P,) JAX arrays.
    """
    import jax
    import jax.numpy as jnp

    batches = jnp.stack([own, own_second, shared])  # (3, P, B, F)
    proj = jnp.matmul(batches, directions, precision=jax.lax.Precision.HIGHEST)  # (3, P, B, L)
    s = sort_last(jnp.swapaxes(proj, 2, 3))  # (3, P, L, B)
    per_direction = jnp.abs(s[1:] - s[:1]).mean(axis=-1)  # (2, P, L)
    d = (per_direction / norms).mean(axis=-1)  # (2, P)
    return d[0], d[1]


def sort_last(x):
    """``jnp.sort(x, axis=-1)``, inside a compiled program; on a CPU, NumPy's sort through a
    host callback: XLA's CPU sort took 14.6 ms for (50, 12, 256) float32 where NumPy's took
    0.10 ms and the callback inside a ``lax.scan`` 0.23 ms (docs/performance.md). Sorting is
    exact, so both give the same values."""
    import jax
    import jax.numpy as jnp

    if jax.default_backend() != "cpu":
        return jnp.sort(x, axis=-1)
    return jax.pure_callback(lambda a: np.sort(a, axis=-1), jax.ShapeDtypeStruct(x.shape, x.dtype),
                             x, vmap_method="expand_dims")


def per_pair(pair_distance, own: np.ndarray, own_second: np.ndarray,
             shared: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(d_self, d_share)`` from ``pair_distance(x, y) -> float`` on every pair's (B, F)
    batches: ``pair_distance(own[p], own_second[p])`` and ``pair_distance(own[p], shared[p])``,
    in that order for p = 0, 1, ..."""
    d = np.asarray([(pair_distance(a, s), pair_distance(a, n))
                    for a, s, n in zip(own, own_second, shared)], np.float64).reshape(-1, 2)
    return d[:, 0], d[:, 1]


def batch_max_sliced(own, own_second, shared, seeds, n_candidates: int,
                     n_iter: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """:func:`otshare.ot.max_sliced_wasserstein` of every pair; ``seeds`` (P,) the search's
    seed per pair, used by both of its distances."""
    from otshare.ot import max_sliced_wasserstein

    d = [(max_sliced_wasserstein(a, s, n_candidates=n_candidates, n_iter=n_iter, seed=int(seed)),
          max_sliced_wasserstein(a, n, n_candidates=n_candidates, n_iter=n_iter, seed=int(seed)))
         for a, s, n, seed in zip(own, own_second, shared, seeds)]
    d = np.asarray(d, np.float64).reshape(-1, 2)
    return d[:, 0], d[:, 1]


def batch_sinkhorn(own, own_second, shared, relative_reg: float) -> tuple[np.ndarray, np.ndarray]:
    """The entropic transport cost (:func:`otshare.ot.kernels.sinkhorn_distance_jax`, Euclidean
    cost) of every pair, with the regularisation ``relative_reg`` times the median pairwise
    distance within the pair's own batch (at least 1e-6)."""
    import ot

    from otshare.ot.kernels import sinkhorn_distance_jax

    d = []
    for a, s, n in zip(own, own_second, shared):
        scale = float(np.median(ot.dist(a, a, metric="euclidean")))
        reg = relative_reg * max(scale, 1e-6)
        d.append((float(sinkhorn_distance_jax(a, s, reg)), float(sinkhorn_distance_jax(a, n, reg))))
    d = np.asarray(d, np.float64).reshape(-1, 2)
    return d[:, 0], d[:, 1]


def _w1(x: np.ndarray, y: np.ndarray) -> float:
    """:func:`otshare.ot.wasserstein` of two uniform (B, F) batches without its input checks."""
    import ot

    a = np.full(x.shape[0], 1.0 / x.shape[0])
    b = np.full(y.shape[0], 1.0 / y.shape[0])
    return float(ot.emd2(a, b, ot.dist(x.astype(np.float64), y.astype(np.float64),
                                       metric="euclidean")))


def batch_exact(own, own_second, shared) -> tuple[np.ndarray, np.ndarray]:
    """Exact W_1 (POT's network simplex, Euclidean cost, float64) of every pair."""
    return per_pair(_w1, own, own_second, shared)
