"""Input validation and cost matrices shared by every OT function.

Every public OT function goes through these helpers so that bad input fails the same way
everywhere: a ``ValueError`` whose message names the argument and says what is allowed.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import ot

from otshare.errors import UserError

Metric = Literal["euclidean", "sqeuclidean", "cityblock"]
METRICS: tuple[str, ...] = ("euclidean", "sqeuclidean", "cityblock")

# Weights must sum to one within this tolerance (relative to 1); float32 histograms of a few
# thousand bins sum to 1 within ~1e-6, so 1e-5 accepts them and rejects real mistakes.
WEIGHT_SUM_TOL = 1e-5


def as_samples(x: object, name: str) -> np.ndarray:
    """Return ``x`` as a float64 array of shape (n, d); a 1-D array is read as n points in 1-D."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UserError(f"{name} must be a numeric array of shape (n, d): {err}") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise UserError(f"{name} must have shape (n, d) or (n,), got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise UserError(f"{name} is empty: give at least one sample")
    if arr.shape[1] == 0:
        raise UserError(f"{name} has zero features: give samples of dimension d >= 1")
    if not np.all(np.isfinite(arr)):
        raise UserError(f"{name} contains NaN or inf: every sample coordinate must be finite")
    return arr


def as_weights(w: object | None, n: int, name: str) -> np.ndarray:
    """Return weights of length ``n`` (uniform if ``w`` is None), checked to be a probability vector."""
    if w is None:
        return np.full(n, 1.0 / n)
    try:
        arr = np.asarray(w, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UserError(f"{name} must be a numeric array of shape ({n},): {err}") from None
    if arr.shape != (n,):
        raise UserError(f"{name} must have shape ({n},) to match its samples, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise UserError(f"{name} contains NaN or inf: weights must be finite")
    if np.any(arr < 0):
        raise UserError(f"{name} has negative entries: weights must be >= 0")
    total = float(arr.sum())
    if abs(total - 1.0) > WEIGHT_SUM_TOL:
        raise UserError(
            f"{name} sums to {total:.6g}, not 1: pass probability weights (divide by their sum)"
        )
    return arr


def check_pair(
    x: object, y: object, a: object | None = None, b: object | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate two weighted sample sets living in the same space."""
    xs = as_samples(x, "x")
    ys = as_samples(y, "y")
    if xs.shape[1] != ys.shape[1]:
        raise UserError(
            f"x and y must have the same dimension d, got x {xs.shape} and y {ys.shape}"
        )
    return xs, ys, as_weights(a, xs.shape[0], "a"), as_weights(b, ys.shape[0], "b")


def check_metric(metric: str) -> str:
    if metric not in METRICS:
        raise UserError(f"metric must be one of {', '.join(METRICS)}; got {metric!r}")
    return metric


def check_p(p: float) -> float:
    try:
        pf = float(p)
    except (TypeError, ValueError):
        raise UserError(f"p must be a number >= 1, got {p!r}") from None
    if not np.isfinite(pf) or pf < 1:
        raise UserError(f"p must be a finite number >= 1, got {p!r}")
    return pf


def check_positive(value: float, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{name} must be a positive number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise UserError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def check_count(value: int, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise UserError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def cost_matrix(x: np.ndarray, y: np.ndarray, metric: str, p: float = 1.0) -> np.ndarray:
    """Ground cost ``M[i, j] = d(x_i, y_j) ** p`` with ``d`` the named metric (via POT's ``ot.dist``)."""
    m = ot.dist(x, y, metric=check_metric(metric))
    return m if p == 1 else m**p
