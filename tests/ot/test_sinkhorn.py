"""Sinkhorn against POT's log-domain solver; stability at small reg; the divergence."""

import warnings

import numpy as np
import ot
import pytest

from otshare.ot import sinkhorn, sinkhorn_divergence, wasserstein


@pytest.mark.parametrize("reg", [0.5, 1.0, 5.0])
def test_matches_pot_log_solver_where_both_converge(reg):
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(20, 3)), rng.normal(size=(25, 3)) + 0.5
    a, b = rng.random(20), rng.random(25)
    a, b = a / a.sum(), b / b.sum()
    m = ot.dist(x, y, metric="euclidean")
    plan, log = ot.sinkhorn(a, b, m, reg, method="sinkhorn_log", stopThr=1e-12,
                            numItermax=100_000, log=True)
    assert log["err"][-1] < 1e-10  # POT converged
    r = sinkhorn(x, y, a, b, reg=reg)
    assert r.converged
    assert r.value == pytest.approx(float(np.sum(plan * m)), rel=1e-7)
    np.testing.assert_allclose(r.plan, plan, atol=1e-9)


def test_small_reg_is_finite_and_tends_to_exact():
    # Costs up to ~30 with reg 0.01: exp(-M/reg) underflows to 0 in the direct scaling.
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=(15, 2)) * 10, rng.normal(size=(15, 2)) * 10 + 5
    m = ot.dist(x, y, metric="euclidean")
    assert np.exp(-m / 0.01).min() == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = sinkhorn(x, y, reg=0.01, max_iter=20_000)
    assert np.isfinite(r.value) and np.all(np.isfinite(r.plan))
    assert r.value == pytest.approx(wasserstein(x, y), rel=1e-3)


def test_large_reg_tends_to_independent_coupling():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(10, 2)), rng.normal(size=(12, 2))
    m = ot.dist(x, y, metric="euclidean")
    r = sinkhorn(x, y, reg=1e4)
    assert r.value == pytest.approx(m.mean(), rel=1e-3)


def test_warns_with_advice_when_not_converged():
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=(30, 2)), rng.normal(size=(30, 2)) + 3
    with pytest.warns(RuntimeWarning, match="increase max_iter or reg"):
        r = sinkhorn(x, y, reg=0.01, max_iter=3)
    assert not r.converged and r.iterations == 3


def test_zero_weight_points_are_ignored():
    x = np.array([[0.0], [1.0], [5.0]])
    y = np.array([[0.0], [1.0]])
    full = sinkhorn(x, y, [0.5, 0.5, 0.0], reg=0.2)
    part = sinkhorn(x[:2], y, reg=0.2)
    assert full.value == pytest.approx(part.value, rel=1e-12)
    assert np.all(full.plan[2] == 0)


def test_divergence_is_zero_on_identical_and_positive_otherwise():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(20, 2))
    assert sinkhorn_divergence(x, x, reg=0.5) == pytest.approx(0.0, abs=1e-9)
    assert sinkhorn_divergence(x, x + 1.0, reg=0.5) > 0.1


def test_divergence_matches_a_float64_recomputation_from_pot_plans():
    rng = np.random.default_rng(6)
    x, y = rng.normal(size=(12, 2)), rng.normal(size=(9, 2)) + 1
    a, b = np.full(12, 1 / 12), np.full(9, 1 / 9)
    reg = 0.7

    def loss(u, v, wu, wv):
        m = ot.dist(u, v, metric="euclidean")
        p = ot.sinkhorn(wu, wv, m, reg, method="sinkhorn_log", stopThr=1e-13, numItermax=10**5)
        return np.sum(p * m) + reg * np.sum(p * np.log(p / np.outer(wu, wv)))

    ref = loss(x, y, a, b) - 0.5 * loss(x, x, a, a) - 0.5 * loss(y, y, b, b)
    assert sinkhorn_divergence(x, y, reg=reg) == pytest.approx(ref, rel=1e-6)
