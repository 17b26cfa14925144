"""Intervals and pairwise verdicts of a comparison's arms, from their per-run scores alone.

Pure functions of (runs, tasks) arrays, so that arms run in separate comparisons of one plan
(scripts/merge_compare.py) get the report's own numbers. With fewer than
:data:`~otshare.experiments.report.verdicts.MIN_SEEDS` seeds the point estimates are given with
NaN bounds and the verdict "not computed".
"""

from __future__ import annotations

import math

import numpy as np

from otshare.experiments import aggregate as agg
from otshare.experiments.report.common import N_BOOT, diff_ci
from otshare.experiments.report.verdicts import (
    MARGIN,
    MIN_SEEDS,
    compare_pair,
    not_computed,
)

__all__ = ["cell", "ci_of", "diff_or_point", "improvement_or_point", "pair_of"]


def ci_of(scores: np.ndarray, enough: bool, statistic=agg.mean) -> agg.CI:
    """``statistic`` of ``scores`` (runs, tasks) with its stratified bootstrap CI, or with NaN
    bounds ("not computed") when the runs are too few seeds."""
    if enough:
        return agg.bootstrap_ci(scores, statistic, N_BOOT)
    return agg.CI(statistic(scores), math.nan, math.nan)


def cell(ci: agg.CI) -> str:
    """An estimate with its interval, as the report's tables show it."""
    if math.isnan(ci.low):
        return f"{ci.estimate:.3f} [CI not computed]"
    return ci.format()


def diff_or_point(a: np.ndarray, b: np.ndarray, enough: bool) -> agg.CI:
    """``mean(a) - mean(b)`` with its bootstrap CI, or with NaN bounds without enough seeds."""
    if enough:
        return diff_ci(a, b)
    return agg.CI(float(a.mean() - b.mean()), math.nan, math.nan)


def improvement_or_point(a: np.ndarray, b: np.ndarray, enough: bool) -> agg.CI:
    """The probability of improvement of ``a`` over ``b`` (runs x tasks each) with its CI
    (:func:`~otshare.experiments.aggregate.improvement_ci`), or with NaN bounds without enough
    seeds."""
    if enough:
        return agg.improvement_ci(a, b, N_BOOT)
    return agg.CI(agg.probability_of_improvement(a, b), math.nan, math.nan)


def pair_of(x_auc: np.ndarray, y_auc: np.ndarray, x: str, y: str,
            margin: float = MARGIN) -> tuple[agg.CI, str]:
    """The mean AUC of arm ``x`` minus arm ``y``'s (runs x tasks each) with its CI, and the
    pairwise verdict (:func:`~otshare.experiments.report.verdicts.compare_pair`); the point
    difference and "not computed" with fewer than :data:`MIN_SEEDS` seeds of either."""
    seeds = min(len(x_auc), len(y_auc))
    d = diff_or_point(x_auc, y_auc, seeds >= MIN_SEEDS)
    return d, compare_pair(d, x, y, margin) if seeds >= MIN_SEEDS else not_computed(seeds)
