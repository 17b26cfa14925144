"""The sharing weights of a comparison: the task x task matrix per weighting rule, its rank
correlation with the declared groups, and the weights figure (heatmaps and over training)."""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from otshare.experiments.report.common import FIG_DIR, Doc, Run, pyplot, to_float
from otshare.sharing import CONSTANT_WEIGHT_RULES
from otshare.train.progress import short_task

__all__ = ["CONSTANT_WEIGHT_RULES", "group_matrix", "nanmean", "has_groups", "plot_weights",
           "rank_correlation", "weight_matrix", "weight_series"]

TICK_PT = 8
"""Font size of the weights figure's tick labels and legend (readable at the figure's size)."""
LABEL_CHARS = 28
"""Longest task label on the weights figure's axis; longer ones are cut with an ellipsis."""


def _abbreviate(label: str, chars: int = LABEL_CHARS) -> str:
    """A task label (as :func:`~otshare.train.progress.short_task` abbreviates it) for a figure's
    axis: keyword names that the values explain dropped, then cut to ``chars`` characters (an
    ellipsis marks the cut).

    >>> _abbreviate("MC:n_goals=2,target_color=red,size=8")
    'MC:2 goals,red,size=8'
    >>> _abbreviate("EmptyRoom-TopLeft-v0:size=8-and-a-long-tail", 20)
    'EmptyRoom-TopLeft-v…'
    """
    import re

    label = re.sub(r"n_goals=(\d+)", r"\1 goals", label).replace("target_color=", "")
    return label if len(label) <= chars else label[:chars - 1] + "…"


def weight_matrix(run: Run, tasks: Sequence[str]) -> np.ndarray:
    """(n, n) mean share weight over the run, ``[i, j]`` = receiver i, other task j (weighted by
    the number of share decisions of each window); NaN on the diagonal and for pairs never drawn."""
    index = {t: i for i, t in enumerate(tasks)}
    total = np.zeros((len(tasks), len(tasks)))
    count = np.zeros_like(total)
    for row in run.sharing:
        i, j = index.get(row.get("task")), index.get(row.get("other"))
        w, n = to_float(row.get("share_weight")), to_float(row.get("updates"))
        if i is None or j is None or math.isnan(w) or math.isnan(n):
            continue
        total[i, j] += w * n
        count[i, j] += n
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def weight_series(run: Run, tasks: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Steps (k,) and weights (k, n, n) per logging window (NaN where a pair was not drawn)."""
    index = {t: i for i, t in enumerate(tasks)}
    steps = sorted({to_float(r.get("total_step")) for r in run.sharing})
    pos = {s: k for k, s in enumerate(steps)}
    out = np.full((len(steps), len(tasks), len(tasks)), np.nan)
    for row in run.sharing:
        i, j = index.get(row.get("task")), index.get(row.get("other"))
        if i is not None and j is not None:
            out[pos[to_float(row.get("total_step"))], i, j] = to_float(row.get("share_weight"))
    return np.asarray(steps), out


def nanmean(x, axis=None):
    """``np.nanmean`` without its warning for all-NaN slices (the diagonal): NaN there."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=axis)


def group_matrix(group_ids: Sequence[int]) -> np.ndarray:
    """The oracle's weights: 1 where two tasks share a group, 0 across; NaN on the diagonal."""
    g = np.asarray(group_ids)
    m = (g[:, None] == g[None, :]).astype(float)
    np.fill_diagonal(m, np.nan)
    return m


def rank_correlation(matrix: np.ndarray, groups: np.ndarray) -> float:
    """Spearman's rank correlation of the off-diagonal entries of a weight matrix with those of
    the groups' matrix (NaN if either is constant there or entries are missing)."""
    from scipy.stats import spearmanr

    mask = ~np.isnan(groups) & ~np.isnan(matrix)
    x, y = matrix[mask], groups[mask]
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    return float(spearmanr(x, y).statistic)


def has_groups(group_ids: Sequence[int]) -> bool:
    """Whether declared groups give the oracle matrix both values (some pair within, some across)."""
    m = group_matrix(group_ids)
    vals = m[~np.isnan(m)]
    return vals.size > 0 and np.ptp(vals) > 0


# --------------------------------------------------------------------------- the figure
def plot_weights(doc: Doc, root: Path, arms: dict, tasks: Sequence[str],
                 group_ids: Sequence[int], prefix: str = "") -> dict:
    """The weights figure of the weighting arms (``arms``: name -> ArmResults): each arm's mean
    task x task matrix (heatmap) and its weights over training; returns per arm the matrix and
    its rank correlation with the declared groups (for compare.json), {} if no arm weighs."""
    weighted = {a: r for a, r in arms.items() if r.rule not in CONSTANT_WEIGHT_RULES}
    out = {}
    if not weighted or len(tasks) < 2:  # one task: no pair of tasks, nothing was shared
        return out
    plt = pyplot()
    n = len(tasks)
    labels = [f"{i}: {_abbreviate(short_task(t, True))}" for i, t in enumerate(tasks)]
    grouped = has_groups(group_ids)
    gm = group_matrix(group_ids)
    fig, axes = plt.subplots(len(weighted), 2, figsize=(11, 3.8 * len(weighted)), squeeze=False)
    for row, (name, arm) in enumerate(weighted.items()):
        mats = np.array([weight_matrix(r, tasks) for r in arm.runs])
        mean = nanmean(mats, axis=0)
        ax = axes[row][0]
        im = ax.imshow(mean, vmin=0, vmax=1, cmap="viridis")
        for i, j in itertools.product(range(n), range(n)):
            if np.isfinite(mean[i, j]):
                ax.text(j, i, f"{mean[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="w" if mean[i, j] < 0.6 else "k")
        ax.set_xticks(range(n), [str(i) for i in range(n)], fontsize=TICK_PT)
        ax.set_yticks(range(n), labels, fontsize=TICK_PT)
        ax.set_xlabel("other task j")
        ax.set_title(f"{name}: mean weight, receiver i <- j", fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.046)
        ax = axes[row][1]
        series = [weight_series(r, tasks) for r in arm.runs]
        steps = series[0][0]
        stack = np.array([s[1] for s in series if s[0].shape == steps.shape])
        if grouped:
            within, across = ~np.isnan(gm) & (gm == 1), ~np.isnan(gm) & (gm == 0)
            for mask, lab in ((within, "within groups"), (across, "across groups")):
                ax.plot(steps, nanmean(stack[:, :, mask], axis=(0, 2)), label=lab)
        else:
            for i, j in itertools.product(range(n), range(n)):
                if i != j and np.isfinite(stack[:, :, i, j]).any():
                    ax.plot(steps, nanmean(stack[:, :, i, j], axis=0), label=f"{i} <- {j}",
                            lw=1)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("total environment steps")
        ax.set_ylabel("mean share weight")
        ax.set_title(f"{name}: weight over training (mean over seeds)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=TICK_PT)
        ax.legend(fontsize=TICK_PT, ncol=2)
        corr = np.array([rank_correlation(m, gm) for m in mats]) if grouped else np.array([])
        out[name] = {"matrix": mean, "per_seed": mats,
                     "rank_correlation": corr if corr.size else None}
    fig.suptitle(doc.cap("sharing weights"), fontsize=10)
    fig.tight_layout()
    path = root / FIG_DIR / f"{prefix}weights.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    doc.figure(path, root, "sharing weight per (receiver, other task): mean over training and "
               "seeds (left), and over training (right)")
    return out
