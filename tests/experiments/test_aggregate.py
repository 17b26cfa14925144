"""Aggregation against hand-computed statistics."""

import numpy as np
import pytest

from otshare.experiments import aggregate as agg


def test_mean_and_iqm_by_hand():
    assert agg.mean([[1.0, 2.0], [3.0, 6.0]]) == 3.0
    # 8 entries: drop the 2 lowest and the 2 highest -> mean(2, 3, 4, 5) = 3.5
    assert agg.iqm([0, 1, 2, 3, 4, 5, 6, 100]) == pytest.approx(3.5)
    # 4 entries: middle two
    assert agg.iqm([[10.0, 1.0], [4.0, 2.0]]) == pytest.approx((2 + 4) / 2)
    # 7 entries: floor(7 / 4) = 1 cut on each side -> mean of x[1..5]
    x = [0.0, 2.0, 3.0, 4.0, 5.0, 9.0, 60.0]
    assert agg.iqm(x) == pytest.approx((2 + 3 + 4 + 5 + 9) / 5)
    # 15 entries (5 seeds x 3 tasks): 3 cut on each side
    x = np.arange(15.0) ** 2
    assert agg.iqm(x.reshape(5, 3)) == pytest.approx(np.mean(x[3:12]))
    # one and two entries: the value, the mean
    assert agg.iqm([7.0]) == 7.0
    assert agg.iqm([1.0, 3.0]) == 2.0


def test_iqm_matches_scipy_trim_mean():
    from scipy.stats import trim_mean

    for n in (40, 15, 7, 6):
        x = np.random.default_rng(n).normal(size=n)
        assert agg.iqm(x) == pytest.approx(trim_mean(x, 0.25))


def test_bootstrap_ci_is_the_float64_recomputation_with_the_same_seed():
    rng = np.random.default_rng(1)
    scores = rng.uniform(size=(5, 3))  # 5 seeds, 3 tasks
    ci = agg.bootstrap_ci(scores, agg.mean, n_boot=500, seed=7)
    # recompute: resample seeds within each task (stratum)
    r = np.random.default_rng(7)
    idx = r.integers(0, 5, size=(500, 5, 3))
    stats = np.array([np.mean([scores[idx[b, :, t], t] for t in range(3)]) for b in range(500)])
    lo, hi = np.quantile(stats, [0.025, 0.975])
    assert ci.estimate == pytest.approx(scores.mean())
    assert (ci.low, ci.high) == (pytest.approx(lo, abs=1e-12), pytest.approx(hi, abs=1e-12))


def test_bootstrap_ci_bounds_and_determinism():
    scores = np.random.default_rng(0).normal(size=(6, 2))
    ci = agg.bootstrap_ci(scores, agg.iqm, n_boot=300, seed=0)
    assert scores.min() <= ci.low <= ci.estimate <= ci.high <= scores.max()
    assert agg.bootstrap_ci(scores, agg.iqm, n_boot=300, seed=0) == ci
    # constant scores: a zero-width interval; one run: collapses to the estimate
    assert agg.bootstrap_ci(np.ones((4, 2))) == agg.CI(1.0, 1.0, 1.0)
    assert agg.bootstrap_ci([[0.5, 1.5]]) == agg.CI(1.0, 1.0, 1.0)


def test_stratification_keeps_every_task():
    # task 0 always 0, task 1 always 10: any stratified resample has mean 5 exactly
    scores = np.array([[0.0, 10.0]] * 4)
    ci = agg.bootstrap_ci(scores, n_boot=200)
    assert ci == agg.CI(5.0, 5.0, 5.0)


def test_bootstrap_groups_difference():
    a = np.array([1.0, 1.2, 0.8, 1.0])
    b = np.array([0.0, 0.1, -0.1, 0.0])
    ci = agg.bootstrap_groups([a, b], lambda g: g[0].mean() - g[1].mean(), n_boot=400)
    assert ci.estimate == pytest.approx(1.0)
    assert 0.7 < ci.low <= 1.0 <= ci.high < 1.3
    assert ci.excludes(0.0) == "above"


def test_bootstrap_groups_is_the_recomputation_with_the_same_seed():
    rng = np.random.default_rng(2)
    a, b = rng.uniform(size=(5, 2)), rng.uniform(size=(4, 2))  # two setups: 5 and 4 seeds, 2 tasks
    fn = lambda g: g[0].mean() - g[1].mean()  # noqa: E731
    ci = agg.bootstrap_groups([a, b], fn, n_boot=300, seed=11)
    # recompute: per resample, each group draws its runs with replacement within each task
    r = np.random.default_rng(11)
    stats = []
    for _ in range(300):
        ia = r.integers(0, 5, size=(5, 2))
        ib = r.integers(0, 4, size=(4, 2))
        ra = np.array([[a[ia[s, t], t] for t in range(2)] for s in range(5)])
        rb = np.array([[b[ib[s, t], t] for t in range(2)] for s in range(4)])
        stats.append(ra.mean() - rb.mean())
    lo, hi = np.quantile(stats, [0.025, 0.975])
    assert ci.estimate == pytest.approx(a.mean() - b.mean())
    assert (ci.low, ci.high) == (pytest.approx(lo, abs=1e-12), pytest.approx(hi, abs=1e-12))
    assert ci.high - ci.low > 0.05  # resampling with replacement moves the mean


def test_invalid_scores():
    with pytest.raises(ValueError, match="NaN"):
        agg.mean([1.0, np.nan])
    with pytest.raises(ValueError, match="non-empty"):
        agg.bootstrap_ci([])


def _rows(values, steps, tasks=("a", "b")):
    return [{"task": t, "total_step": str(s), "eval_return": str(values[i][j])}
            for i, s in enumerate(steps) for j, t in enumerate(tasks)]


def test_learning_curve_by_hand():
    run0 = _rows([[0.0, 1.0], [1.0, 1.0]], [100, 200])
    run1 = _rows([[0.0, 0.0], [0.5, 1.0], [1.0, 1.0]], [100, 200, 300])  # one step further
    c = agg.learning_curve({"s0": run0, "s1": run1}, n_boot=200)
    np.testing.assert_array_equal(c.steps, [100, 200])  # only steps every run reached
    np.testing.assert_allclose(c.mean, [(0 + 1 + 0 + 0) / 4, (1 + 1 + 0.5 + 1) / 4])
    assert c.values.shape == (2, 2, 2) and c.tasks == ("a", "b") and c.runs == ("s0", "s1")
    assert np.all(c.low <= c.mean) and np.all(c.mean <= c.high)


def test_auc_by_hand():
    assert float(agg.auc([0, 1, 2], np.array([0.0, 1.0, 1.0]))) == pytest.approx(0.75)
    # until between points: interpolate 0.5 at step 0.5 -> area 0.125 over length 0.5
    assert float(agg.auc([0, 1, 2], np.array([0.0, 1.0, 1.0]), until=0.5)) == pytest.approx(0.25)
    out = agg.auc([0, 2], np.array([[0.0, 2.0], [1.0, 1.0]]))
    np.testing.assert_allclose(out, [1.0, 1.0])
