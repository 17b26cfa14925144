"""Bad input raises ValueError naming the argument, for every public function."""

import numpy as np
import pytest

from otshare import ot as ots

X = np.zeros((3, 2))
Y = np.ones((4, 2))

FUNCS = [
    ots.wasserstein,
    ots.greedy_coupling,
    ots.sliced_wasserstein,
    ots.max_sliced_wasserstein,
    ots.sinkhorn,
    ots.sinkhorn_divergence,
    lambda *a, **k: ots.dual_wasserstein(*a, n_steps=1, **k),
]


@pytest.mark.parametrize("func", FUNCS)
@pytest.mark.parametrize(
    "args, match",
    [
        ((np.array([[np.nan, 0.0]]), Y), "x contains NaN"),
        ((X, np.array([[0.0, np.inf]])), "y contains NaN or inf"),
        ((np.zeros((0, 2)), Y), "x is empty"),
        ((X, np.ones((4, 3))), "same dimension"),
        ((X, Y, [0.5, 0.6, -0.1]), "a has negative"),
        ((X, Y, [0.2, 0.2, 0.2]), "a sums to 0.6"),
        ((X, Y, None, [0.25, 0.25]), r"b must have shape \(4,\)"),
        ((X, Y, None, [0.25, 0.25, 0.25, np.nan]), "b contains NaN"),
        ((np.zeros((2, 2, 2)), Y), r"x must have shape \(n, d\)"),
        ((["a", "b"], Y), "x must be a numeric array"),
    ],
)
def test_bad_samples_and_weights(func, args, match):
    with pytest.raises(ValueError, match=match):
        func(*args)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: ots.wasserstein(X, Y, metric="cosine"), "metric must be one of"),
        (lambda: ots.wasserstein(X, Y, p=0.5), "p must be"),
        (lambda: ots.sliced_wasserstein(X, Y, n_projections=0), "n_projections"),
        (lambda: ots.sinkhorn(X, Y, reg=0.0), "reg must be"),
        (lambda: ots.sinkhorn(X, Y, reg=-1), "reg must be"),
        (lambda: ots.sinkhorn(X, Y, max_iter=0), "max_iter"),
        (lambda: ots.max_sliced_wasserstein(X, Y, step=-1), "step"),
    ],
)
def test_bad_parameters(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_one_dimensional_input_is_read_as_points_on_a_line():
    assert ots.wasserstein([0.0, 1.0], [2.0, 3.0]) == pytest.approx(2.0)
