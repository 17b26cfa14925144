"""Exact W_p against POT, closed forms and hypothesis properties."""

import numpy as np
import ot
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from otshare.ot import exact_transport, wasserstein


@pytest.mark.parametrize("metric", ["euclidean", "sqeuclidean", "cityblock"])
@pytest.mark.parametrize("p", [1, 2])
def test_matches_pot_on_random_weighted_inputs(metric, p):
    rng = np.random.default_rng(7)
    for _ in range(5):
        n, m, d = rng.integers(3, 30, size=2).tolist() + [int(rng.integers(1, 6))]
        x, y = rng.normal(size=(n, d)), rng.normal(size=(m, d)) + 1.0
        a, b = rng.random(n), rng.random(m)
        a, b = a / a.sum(), b / b.sum()
        ref = ot.emd2(a, b, ot.dist(x, y, metric=metric) ** p) ** (1 / p)
        assert wasserstein(x, y, a, b, p=p, metric=metric) == pytest.approx(ref, rel=1e-12)


def test_one_dimensional_closed_form():
    # W_1 in 1-D with equal sizes and uniform weights is the mean gap of the sorted samples.
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=50), rng.exponential(size=50)
    expected = np.mean(np.abs(np.sort(x) - np.sort(y)))
    assert wasserstein(x, y) == pytest.approx(expected, rel=1e-12)


def test_translation_gives_norm_of_shift():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(40, 3))
    t = np.array([1.0, -2.0, 2.0])
    assert wasserstein(x, x + t) == pytest.approx(3.0, rel=1e-10)
    assert wasserstein(x, x + t, metric="cityblock") == pytest.approx(5.0, rel=1e-10)


def test_plan_is_feasible_and_cost_consistent():
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=(6, 2)), rng.normal(size=(9, 2))
    r = exact_transport(x, y, p=2)
    assert r.plan.shape == (6, 9)
    np.testing.assert_allclose(r.plan.sum(1), np.full(6, 1 / 6), atol=1e-12)
    np.testing.assert_allclose(r.plan.sum(0), np.full(9, 1 / 9), atol=1e-12)
    assert r.converged and r.marginal_error < 1e-12
    assert r.value == pytest.approx(np.sqrt(r.cost))
    assert r.cost == pytest.approx(np.sum(r.plan * ot.dist(x, y)))


points = arrays(np.float64, st.tuples(st.integers(1, 8), st.just(2)),
                elements=st.floats(-10, 10, allow_nan=False, width=32))


@settings(max_examples=40, deadline=None)
@given(points, points)
def test_metric_axioms(x, y):
    d_xy, d_yx = wasserstein(x, y), wasserstein(y, x)
    assert d_xy >= 0
    assert d_xy == pytest.approx(d_yx, rel=1e-9, abs=1e-9)
    assert wasserstein(x, x) == pytest.approx(0.0, abs=1e-9)
