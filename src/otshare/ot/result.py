"""The result object of the OT solvers that produce a transport plan."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OTResult:
    """A solved transport problem.

    Attributes
    ----------
    value : float
        The distance exactly as the producing function documents it (e.g. ``W_p`` for
        :func:`~otshare.ot.exact_transport`, ``<P, M>`` for :func:`~otshare.ot.sinkhorn`).
    plan : ndarray, shape (n, m)
        The transport plan ``P`` (rows sum to ``a``, columns to ``b``, up to solver tolerance).
    cost : float
        ``<P, M>``, the transport cost under the ground cost ``M`` the solver used.
    iterations : int
        Solver iterations; -1 where the solver does not report them (POT's network simplex).
    converged : bool
        Whether the solver met its stopping criterion.
    marginal_error : float
        ``||P 1 - a||_1 + ||P^T 1 - b||_1`` of the returned plan.
    """

    value: float
    plan: np.ndarray
    cost: float
    iterations: int
    converged: bool
    marginal_error: float

    def __float__(self) -> float:
        return float(self.value)


def marginal_error(plan: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """L1 violation of both marginal constraints of ``plan``."""
    return float(np.abs(plan.sum(1) - a).sum() + np.abs(plan.sum(0) - b).sum())
