"""Greedy coupling (Alg. 1) and the dual critic estimate (Alg. 2)."""

import numpy as np
import pytest

from otshare.ot import dual_wasserstein, greedy_coupling, wasserstein


def test_greedy_hand_computed_case():
    # x arrives as 0 then 2; y at 1 and 3. x=0 takes y=1 (cost 1), x=2 takes the remaining
    # y=3 (cost 1): total 1.0, here equal to W_1.
    assert greedy_coupling([[0.0], [2.0]], [[1.0], [3.0]]) == pytest.approx(1.0)
    # Arrival order matters: x=2 first grabs y=1 (cost 1), x=0 must go to y=3 (cost 3):
    # greedy 2.0 against W_1 = 1.0.
    assert greedy_coupling([[2.0], [0.0]], [[1.0], [3.0]]) == pytest.approx(2.0)
    assert wasserstein([[2.0], [0.0]], [[1.0], [3.0]]) == pytest.approx(1.0)


def test_greedy_splits_mass_across_holes():
    # One pile of mass 1 at 0 and two holes of 0.5 at 1 and at 4: cost 0.5*1 + 0.5*4.
    assert greedy_coupling([[0.0]], [[1.0], [4.0]]) == pytest.approx(2.5)


def test_greedy_is_an_upper_bound_of_exact():
    rng = np.random.default_rng(0)
    for _ in range(10):
        x, y = rng.normal(size=(25, 3)), rng.normal(size=(18, 3))
        a, b = rng.random(25), rng.random(18)
        a, b = a / a.sum(), b / b.sum()
        for metric in ("euclidean", "cityblock"):
            assert greedy_coupling(x, y, a, b, metric=metric) >= (
                wasserstein(x, y, a, b, metric=metric) - 1e-12
            )


def test_greedy_zero_on_identical_inputs():
    x = np.random.default_rng(1).normal(size=(10, 2))
    assert greedy_coupling(x, x) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.slow
def test_dual_estimate_tracks_w1_up_to_a_factor():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(256, 2))
    near = dual_wasserstein(x, x + [1.0, 0.0], n_steps=800, seed=0)
    far = dual_wasserstein(x, x + [3.0, 0.0], n_steps=800, seed=0)
    # Translations give W_1 = 1 and 3; the critic's Lipschitz factor is close to but not 1.
    assert 0.7 < near < 1.5
    assert 2.4 < far < 4.0
    assert far > 2 * near


@pytest.mark.slow
def test_dual_is_reproducible_with_a_seed():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(64, 2)), rng.normal(size=(64, 2)) + 1
    assert dual_wasserstein(x, y, n_steps=50, seed=1) == dual_wasserstein(x, y, n_steps=50, seed=1)
