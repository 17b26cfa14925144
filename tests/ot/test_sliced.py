"""Sliced and max-sliced W: closed forms, POT, high-projection estimates, properties."""

import numpy as np
import ot
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from otshare.ot import (
    max_sliced_wasserstein,
    random_directions,
    sliced_wasserstein,
    sliced_wasserstein_sorted,
    wasserstein,
)


def test_directions_are_unit_and_seeded():
    th = random_directions(100, 5, seed=3)
    np.testing.assert_allclose(np.linalg.norm(th, axis=0), 1.0, atol=1e-12)
    np.testing.assert_array_equal(th, random_directions(100, 5, seed=3))


def test_one_dimensional_equals_exact_weighted():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=13), rng.normal(size=21) + 0.3
    a, b = rng.random(13), rng.random(21)
    a, b = a / a.sum(), b / b.sum()
    for p in (1, 2):
        exact = wasserstein(x, y, a, b, p=p)
        assert sliced_wasserstein(x, y, a, b, p=p, n_projections=3, seed=0) == pytest.approx(exact)
        assert max_sliced_wasserstein(x, y, a, b, p=p, seed=0) == pytest.approx(exact)


def test_matches_pot_with_the_same_directions():
    # POT with p=1 and our function, both fed the same directions, must agree to rounding.
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=(30, 4)), rng.normal(size=(45, 4)) * 2
    a, b = rng.random(30), rng.random(45)
    a, b = a / a.sum(), b / b.sum()
    theta = random_directions(64, 4, seed=11)
    ours = sliced_wasserstein(x, y, a, b, n_projections=64, p=1, seed=11)
    pot = ot.sliced_wasserstein_distance(x, y, a, b, projections=theta, p=1)
    assert ours == pytest.approx(pot, rel=1e-10)
    ours2 = sliced_wasserstein(x, y, a, b, n_projections=64, p=2, seed=11)
    pot2 = ot.sliced_wasserstein_distance(x, y, a, b, projections=theta, p=2)
    assert ours2 == pytest.approx(pot2, rel=1e-10)


def test_fast_path_equals_general_path():
    rng = np.random.default_rng(5)
    x, y = rng.normal(size=(64, 6)), rng.normal(size=(64, 6)) + 1
    theta = random_directions(32, 6, seed=1)
    fast = sliced_wasserstein_sorted(x, y, theta)
    general = float(np.mean(ot.lp.wasserstein_1d(x @ theta, y @ theta, p=1)))
    assert fast == pytest.approx(general, rel=1e-10)
    # float32 inputs, as training passes them, agree to float32 precision
    fast32 = sliced_wasserstein_sorted(x.astype(np.float32), y.astype(np.float32),
                                       theta.astype(np.float32))
    assert fast32 == pytest.approx(general, rel=1e-5)


def test_converges_to_the_high_projection_estimate():
    # Translation by t in d dims: SW_1 = |t| E|theta_1| = |t| Gamma(d/2) / (sqrt(pi) Gamma((d+1)/2)).
    from math import gamma, pi, sqrt

    rng = np.random.default_rng(6)
    x = rng.normal(size=(200, 3))
    t = np.array([3.0, 4.0, 0.0])
    closed = 5.0 * gamma(1.5) / (sqrt(pi) * gamma(2.0))  # = 2.5
    high = sliced_wasserstein(x, x + t, n_projections=50_000, seed=0)
    assert high == pytest.approx(closed, rel=5e-3)
    estimates = [sliced_wasserstein(x, x + t, n_projections=50, seed=s) for s in range(20)]
    assert np.mean(estimates) == pytest.approx(high, rel=2e-2)
    assert np.std(estimates) > 0  # the seed changes the Monte-Carlo estimate


def test_max_sliced_finds_the_translation_direction_and_beats_random():
    rng = np.random.default_rng(8)
    x = rng.normal(size=(100, 8))
    t = rng.normal(size=8)
    t = 2.0 * t / np.linalg.norm(t)
    # Along t/|t| the two sets differ by a pure shift of 2, and no direction does better.
    assert max_sliced_wasserstein(x, x + t, seed=0) == pytest.approx(2.0, rel=1e-3)
    y = rng.normal(size=(100, 8)) * np.linspace(0.5, 3, 8)
    best_random = max(
        sliced_wasserstein(x, y, n_projections=1, seed=s) for s in range(64)
    )
    assert max_sliced_wasserstein(x, y, n_candidates=64, seed=0) >= best_random - 1e-12
    assert max_sliced_wasserstein(x, y, seed=0) <= wasserstein(x, y) + 1e-9


def test_identical_inputs_give_zero():
    x = np.random.default_rng(9).normal(size=(20, 3))
    assert sliced_wasserstein(x, x, seed=0) == 0.0
    assert max_sliced_wasserstein(x, x, seed=0) == 0.0


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 40), st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_sliced_bounded_by_exact(n, d, seed):
    # |theta^T (x - y)| <= |x - y| for unit theta, so SW_1 <= W_1 for every direction set.
    rng = np.random.default_rng(seed)
    x, y = rng.normal(size=(n, d)), rng.normal(size=(n + 1, d))
    sw = sliced_wasserstein(x, y, n_projections=16, seed=seed)
    assert 0 <= sw <= wasserstein(x, y) + 1e-9
