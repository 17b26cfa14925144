"""The JAX kernels used inside training agree with the NumPy/POT references."""

import jax
import jax.numpy as jnp
import numpy as np
import ot
import pytest

from otshare.ot import random_directions, sliced_wasserstein_sorted
from otshare.ot.kernels import (
    cost_matrix_jax,
    sinkhorn_distance_jax,
    sinkhorn_log_jax,
    sliced_backend,
    sliced_wasserstein_jax,
)


def test_sliced_jax_equals_host_kernel():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(256, 147)).astype(np.float32), rng.normal(size=(256, 147)).astype(
        np.float32
    )
    theta = random_directions(50, 147, seed=0, dtype=np.float32)
    host = sliced_wasserstein_sorted(x, y, theta)
    dev = float(jax.jit(sliced_wasserstein_jax)(x, y, theta))
    assert dev == pytest.approx(host, rel=1e-5)


@pytest.mark.parametrize("metric", ["euclidean", "sqeuclidean", "cityblock"])
def test_cost_matrix_matches_pot(metric):
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(7, 3)), rng.normal(size=(5, 3))
    with jax.enable_x64(True):
        got = np.asarray(cost_matrix_jax(jnp.asarray(x), jnp.asarray(y), metric))
    np.testing.assert_allclose(got, ot.dist(x, y, metric=metric), rtol=1e-10, atol=1e-12)


def test_sinkhorn_float32_kernel_matches_pot_log():
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=(64, 5)), rng.normal(size=(64, 5)) + 0.5
    m = ot.dist(x, y, metric="euclidean")
    reg = 0.1 * float(np.median(m))
    a = np.full(64, 1 / 64)
    ref = ot.sinkhorn2(a, a, m, reg, method="sinkhorn_log", stopThr=1e-10, numItermax=10**5)
    got = float(sinkhorn_distance_jax(x.astype(np.float32), y.astype(np.float32), reg,
                                      tol=1e-5, max_iter=10_000))
    assert got == pytest.approx(float(ref), rel=1e-4)


def test_sinkhorn_kernel_reports_iterations_and_error():
    cost = jnp.asarray([[0.0, 1.0], [1.0, 0.0]])
    log_w = jnp.log(jnp.asarray([0.5, 0.5]))
    out = sinkhorn_log_jax(cost, log_w, log_w, 0.05, 1e-6, 500)
    assert int(out.iterations) >= 1 and float(out.error) <= 1e-6
    np.testing.assert_allclose(np.asarray(out.plan).sum(0), [0.5, 0.5], atol=1e-6)
    # Unequal marginals need many sweeps at small reg: the cap must stop the loop.
    log_a, log_b = jnp.log(jnp.asarray([0.3, 0.7])), jnp.log(jnp.asarray([0.6, 0.4]))
    stopped = sinkhorn_log_jax(cost, log_a, log_b, 0.05, 1e-7, 2)
    assert int(stopped.iterations) == 2 and float(stopped.error) > 1e-7


def test_backend_choice_follows_the_device():
    assert sliced_backend() == ("numpy" if jax.default_backend() == "cpu" else "jax")
