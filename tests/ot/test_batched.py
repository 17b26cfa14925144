"""The batched distances of training (otshare.ot.batched) against the library's own checked
distances and POT, pair by pair."""

import numpy as np
import ot
import pytest

from otshare.ot import max_sliced_wasserstein, sliced_wasserstein_sorted
from otshare.ot.batched import batch_exact, batch_max_sliced, batch_sinkhorn, batch_sliced
from otshare.ot.kernels import sinkhorn_distance_jax


def _pairs(k=3, b=32, f=5, seed=0):
    rng = np.random.default_rng(seed)
    own, second, shared = rng.normal(size=(3, k, b, f)).astype(np.float32)
    return own, second, shared + np.linspace(0.0, 2.0, k, dtype=np.float32)[:, None, None]


def test_batch_sliced_equals_the_sorted_kernel_of_each_pair_with_normalised_directions():
    own, second, shared = _pairs()
    g = np.random.default_rng(1).standard_normal((5, 40)).astype(np.float32)
    norms = np.linalg.norm(g, axis=0)
    d_self, d_share = batch_sliced(own, second, shared, g, norms)
    theta = g / norms
    for p in range(len(own)):
        assert d_self[p] == pytest.approx(sliced_wasserstein_sorted(own[p], second[p], theta),
                                          rel=1e-5)
        assert d_share[p] == pytest.approx(sliced_wasserstein_sorted(own[p], shared[p], theta),
                                           rel=1e-5)
    assert d_share[-1] > d_share[0]  # the pair moved furthest is furthest


def test_batch_sliced_of_unit_directions_equals_pot_sliced_with_those_projections():
    own, second, shared = _pairs(k=2, b=16)
    theta = np.random.default_rng(2).standard_normal((5, 30))
    theta /= np.linalg.norm(theta, axis=0)
    _, d_share = batch_sliced(own, second, shared, theta.astype(np.float32), np.ones(30))
    for p in range(2):
        want = ot.sliced_wasserstein_distance(own[p].astype(np.float64),
                                              shared[p].astype(np.float64), p=1,
                                              projections=theta)
        assert d_share[p] == pytest.approx(want, rel=1e-5)


def test_batch_exact_is_pot_emd2_of_each_pair():
    own, second, shared = _pairs(k=2, b=12)
    d_self, d_share = batch_exact(own, second, shared)
    a = np.full(12, 1 / 12)
    for p in range(2):
        for got, y in ((d_self[p], second[p]), (d_share[p], shared[p])):
            m = ot.dist(own[p].astype(np.float64), y.astype(np.float64), metric="euclidean")
            assert got == pytest.approx(ot.emd2(a, a, m), rel=1e-12)


def test_batch_sinkhorn_is_the_kernel_with_the_relative_regularisation():
    own, second, shared = _pairs(k=2, b=12)
    d_self, d_share = batch_sinkhorn(own, second, shared, 0.05)
    for p in range(2):
        reg = 0.05 * float(np.median(ot.dist(own[p], own[p], metric="euclidean")))
        assert d_self[p] == pytest.approx(float(sinkhorn_distance_jax(own[p], second[p], reg)))
        assert d_share[p] == pytest.approx(float(sinkhorn_distance_jax(own[p], shared[p], reg)))


def test_batch_max_sliced_is_the_library_function_with_each_pair_s_seed():
    own, second, shared = _pairs(k=2, b=16)
    d_self, d_share = batch_max_sliced(own, second, shared, [3, 4], n_candidates=8)
    for p, seed in enumerate((3, 4)):
        kw = dict(n_candidates=8, n_iter=20, seed=seed)
        assert d_self[p] == pytest.approx(max_sliced_wasserstein(own[p], second[p], **kw))
        assert d_share[p] == pytest.approx(max_sliced_wasserstein(own[p], shared[p], **kw))
