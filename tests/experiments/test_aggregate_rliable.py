"""The field's statistics against rliable 1.2.0 itself (Agarwal et al. 2021): the point
estimates equal to its own on test matrices, the intervals within the bootstrap's noise."""

import numpy as np
import pytest
import rliable.library as rliable  # a dev dependency (pyproject.toml): these tests need it
import rliable.metrics as rly_metrics

from otshare.experiments import aggregate as agg

SHAPES = [(5, 3), (3, 2), (10, 7), (4, 1)]


@pytest.mark.parametrize("shape", SHAPES)
def test_iqm_and_mean_equal_rliables(shape):
    x = np.random.default_rng(sum(shape)).normal(size=shape)
    assert agg.iqm(x) == pytest.approx(rly_metrics.aggregate_iqm(x), abs=1e-12)
    assert agg.mean(x) == pytest.approx(rly_metrics.aggregate_mean(x), abs=1e-12)


@pytest.mark.parametrize("shape", SHAPES)
def test_probability_of_improvement_equals_rliables(shape):
    rng = np.random.default_rng(sum(shape))
    x = rng.integers(0, 4, size=shape) / 4.0  # a coarse grid: ties between runs
    y = rng.integers(0, 4, size=(shape[0] + 2, shape[1])) / 4.0  # more runs than x
    for a, b in ((x, y), (y, x), (x, x)):
        want = rly_metrics.probability_of_improvement(a, b)
        assert agg.probability_of_improvement(a, b) == pytest.approx(want, abs=1e-12)
    assert agg.probability_of_improvement(x, y) + agg.probability_of_improvement(y, x) \
        == pytest.approx(1.0)


def test_performance_profile_equals_rliables():
    rng = np.random.default_rng(4)
    taus = np.linspace(0.0, 1.0, 21)
    # continuous scores, and scores on the thresholds' own grid (a score equal to tau is not
    # above it)
    for x in (rng.uniform(size=(5, 3)), rng.integers(0, 5, size=(5, 3)) / 4.0):
        profiles, _ = rliable.create_performance_profile({"x": x}, taus, reps=10)
        np.testing.assert_allclose(agg.performance_profile(x, taus), profiles["x"], atol=1e-12)


def test_intervals_agree_with_rliables_within_the_bootstrap_noise():
    """The same stratified percentile bootstrap as rliable's (its resamples come from another
    generator, so the bounds agree up to Monte-Carlo noise, here a few hundredths)."""
    rng = np.random.default_rng(5)
    x, y = rng.uniform(size=(8, 4)), rng.uniform(size=(6, 4)) * 0.8
    np.random.seed(0)  # rliable's resamples draw from NumPy's global generator
    _, ci = rliable.get_interval_estimates(
        {"x": x}, lambda s: np.array([rly_metrics.aggregate_iqm(s)]), reps=4000)
    ours = agg.bootstrap_ci(x, agg.iqm, 4000)
    assert (ours.low, ours.high) == pytest.approx(tuple(ci["x"].ravel()), abs=0.02)
    _, ci = rliable.get_interval_estimates(
        {"xy": (x, y)}, lambda a, b: np.array([rly_metrics.probability_of_improvement(a, b)]),
        reps=2000)
    ours = agg.improvement_ci(x, y, 2000)
    assert (ours.low, ours.high) == pytest.approx(tuple(ci["xy"].ravel()), abs=0.03)
    taus = np.linspace(0.0, 1.0, 11)
    _, cis = rliable.create_performance_profile({"x": x}, taus, reps=2000)
    profile = agg.profile_ci(x, taus, 2000)
    np.testing.assert_allclose(profile.low, cis["x"][0], atol=0.05)
    np.testing.assert_allclose(profile.high, cis["x"][1], atol=0.05)
