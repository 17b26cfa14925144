"""The field's statistics of a comparison (rliable: Agarwal et al. 2021): the probability of
improvement of every pair of arms, and the performance profiles of their per-run AUCs.

The interquartile mean is a column of the arms' table (:mod:`otshare.experiments.report.compare`);
the statistics themselves are :mod:`otshare.experiments.aggregate`'s.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from otshare.experiments import aggregate as agg
from otshare.experiments.report.common import (
    N_BOOT,
    Doc,
    arm_colour,
    pyplot,
    save_figure,
)
from otshare.experiments.report.pairs import cell, improvement_or_point
from otshare.experiments.report.verdicts import MIN_SEEDS

__all__ = ["IMPROVEMENT_TEXT", "PROFILE_POINTS", "improvement_rows", "plot_profiles",
           "profile_taus"]

IMPROVEMENT_TEXT = (
    "P(A > B): the probability that a run of A has a higher AUC than a run of B on the same "
    "task, averaged over tasks (the Mann-Whitney statistic, ties counted half), with its 95% "
    "stratified bootstrap CI (each rule's seeds resampled within each task)")
"""The probability-of-improvement table's rule, in words."""

PROFILE_POINTS = 101
"""Thresholds of a performance profile, evenly spaced over the range of the scores."""


def improvement_rows(aucs: Mapping[str, np.ndarray]) -> tuple[list[list], dict]:
    """For every pair of arms (per-run AUCs, runs x tasks) the probability of improvement of the
    first over the second with its CI (not computed below :data:`MIN_SEEDS` seeds of either):
    the table's rows and the numbers for JSON."""
    rows, data = [], {}
    for x, y in itertools.combinations(list(aucs), 2):
        enough = min(len(aucs[x]), len(aucs[y])) >= MIN_SEEDS
        ci = improvement_or_point(aucs[x], aucs[y], enough)
        rows.append([f"P({x} > {y})", cell(ci)])
        data[f"{x} - {y}"] = ci.__dict__
    return rows, data


def profile_taus(aucs: Mapping[str, np.ndarray], points: int = PROFILE_POINTS) -> np.ndarray:
    """Thresholds spanning every arm's scores, from just below the lowest to the highest.

    >>> np.round(profile_taus({"a": np.array([[0.0, 1.0]])}, points=3), 4).tolist()
    [-0.001, 0.4995, 1.0]
    """
    values = np.concatenate([a.ravel() for a in aucs.values()])
    low, high = float(values.min()), float(values.max())
    pad = max(1e-3 * (high - low), 1e-3)
    return np.linspace(low - pad, high, points)


def plot_profiles(doc: Doc, root: Path, aucs: Mapping[str, np.ndarray],
                  prefix: str = "") -> dict:
    """The performance profiles of the arms' per-run AUCs (the share of runs and tasks whose AUC
    is above each threshold, with its pointwise 95% stratified bootstrap band where an arm has
    :data:`MIN_SEEDS` seeds) as one figure; return their numbers."""
    taus = profile_taus(aucs)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    data = {"taus": taus}
    for name, auc in aucs.items():
        p = agg.profile_ci(auc, taus, N_BOOT)
        colour = arm_colour(name)
        ax.plot(taus, p.fraction, label=f"{name} (n={len(auc)})", color=colour)
        if len(auc) >= MIN_SEEDS:
            ax.fill_between(taus, p.low, p.high, alpha=0.2, color=colour)
        data[name] = {"fraction": p.fraction, "low": p.low, "high": p.high}
    ax.set_xlabel("AUC of the evaluation return (threshold tau)")
    ax.set_ylabel("fraction of runs x tasks with AUC > tau")
    ax.set_title(doc.cap("performance profiles"), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    save_figure(doc, fig, root, f"{prefix}performance_profiles.png",
                "performance profiles of the per-run, per-task AUC: the fraction of runs and "
                "tasks above each threshold, with its 95% stratified bootstrap band (none with "
                f"fewer than {MIN_SEEDS} seeds); a curve above another everywhere dominates it")
    return data
