r"""Statistics over seeds: mean, interquartile mean, stratified bootstrap confidence intervals.

Pure functions on NumPy arrays (and on the row dictionaries of ``metrics.csv``), in the spirit of
rliable (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice").

Scores are arranged as a matrix ``scores[run, task]``: one row per independent run (seed), one
column per task (a *stratum*). The point estimates pool every entry:

.. math::

    \bar{x} = \frac{1}{RT}\sum_{r,t} x_{rt}, \qquad
    \mathrm{IQM}(x) = \text{mean of the middle 50\% of the sorted } RT \text{ entries},

where the IQM discards the bottom and top 25% of the entries (fractional entries at the cut are
weighted, exactly as ``scipy.stats.trim_mean(x, 0.25)`` does when 25% of the count is whole; see
:func:`iqm`).

The 95% *stratified bootstrap* CI resamples, for each task independently, ``R`` runs with
replacement from that task's ``R`` runs (so every task keeps its weight), recomputes the statistic
on the resampled matrix, and returns the 2.5% and 97.5% percentiles of ``n_boot`` resamples
(percentile method). The generator is ``numpy.random.default_rng(seed)``, so the interval is
reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "CI",
    "Curve",
    "auc",
    "bootstrap_ci",
    "bootstrap_groups",
    "iqm",
    "learning_curve",
    "mean",
    "summarize",
]

Statistic = Callable[[np.ndarray], float]

DEFAULT_BOOT = 2000
DEFAULT_SEED = 0


def _matrix(scores) -> np.ndarray:
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.size == 0:
        raise ValueError(
            f"scores must be a non-empty (runs,) or (runs, tasks) array, got shape {x.shape}"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError("scores contains NaN or inf; drop missing runs before aggregating")
    return x


def mean(scores) -> float:
    """Mean of every entry of ``scores`` (runs,) or (runs, tasks).

    >>> mean([[0.0, 1.0], [1.0, 2.0]])
    1.0
    """
    return float(_matrix(scores).mean())


def iqm(scores) -> float:
    """Interquartile mean: the mean of the middle 50% of all entries of ``scores``.

    With ``n`` entries sorted, the lowest and highest ``n/4`` are removed; when ``n/4`` is not a
    whole number the entries straddling the cuts count with the fraction left inside (so the IQM
    is continuous in the data and equals the mean of the 2 middle values of 4, the middle value of
    1 or 2 entries' mean, etc.).

    >>> iqm([1.0, 2.0, 3.0, 4.0])   # middle two: (2 + 3) / 2
    2.5
    >>> iqm([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0])   # middle four: 2, 3, 4, 5
    3.5
    """
    x = np.sort(_matrix(scores).ravel())
    n = x.size
    cut = n / 4.0
    # weight of each sorted entry i (covering [i, i+1)) inside [cut, n - cut)
    lo = np.arange(n, dtype=np.float64)
    w = np.clip(np.minimum(lo + 1, n - cut) - np.maximum(lo, cut), 0.0, 1.0)
    return float(np.sum(w * x) / np.sum(w))


@dataclass(frozen=True)
class CI:
    """A point estimate with its 95% bootstrap interval."""

    estimate: float
    low: float
    high: float

    def excludes(self, value: float) -> str | None:
        """``"above"`` if the whole interval lies above ``value``, ``"below"`` if below, else None."""
        if self.low > value:
            return "above"
        if self.high < value:
            return "below"
        return None

    def format(self, digits: int = 3) -> str:
        return f"{self.estimate:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def bootstrap_ci(
    scores,
    statistic: Statistic = mean,
    n_boot: int = DEFAULT_BOOT,
    seed: int = DEFAULT_SEED,
    confidence: float = 0.95,
) -> CI:
    """Stratified bootstrap percentile CI of ``statistic`` over runs.

    Parameters
    ----------
    scores : array_like, shape (runs,) or (runs, tasks)
        One row per run (seed); a 1-D array is one task.
    statistic : callable
        ``(runs, tasks) array -> float``; :func:`mean` (default) or :func:`iqm`.
    n_boot : int
        Number of bootstrap resamples.
    seed : int
        Seed of ``numpy.random.default_rng``.
    confidence : float
        Coverage of the interval (0.95: the 2.5% and 97.5% percentiles).

    Returns
    -------
    CI
        ``statistic(scores)`` and the interval. With a single run per task the interval collapses
        to the point estimate (there is nothing to resample).

    Notes
    -----
    Resample ``b`` draws, for every task ``t`` independently, indices ``i_{b,1..R,t}`` uniformly
    from ``0..R-1`` (one ``rng.integers(0, R, size=(n_boot, R, T))`` call) and evaluates
    ``statistic(scores[i_{b,:,t}, t])``.
    """
    x = _matrix(scores)
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    runs, tasks = x.shape
    estimate = float(statistic(x))
    if runs == 1:
        return CI(estimate, estimate, estimate)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, runs, size=(n_boot, runs, tasks))
    cols = np.arange(tasks)[None, None, :]
    resampled = x[idx, cols]  # (n_boot, runs, tasks)
    if statistic is mean:
        stats = resampled.mean(axis=(1, 2))
    else:
        stats = np.array([statistic(r) for r in resampled])
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stats, [alpha, 1 - alpha])
    return CI(estimate, float(low), float(high))


def bootstrap_groups(
    groups: Sequence,
    fn: Callable[[list[np.ndarray]], float],
    n_boot: int = DEFAULT_BOOT,
    seed: int = DEFAULT_SEED,
    confidence: float = 0.95,
) -> CI:
    """Stratified bootstrap CI of a statistic of several independent groups of runs.

    Parameters
    ----------
    groups : sequence of array_like, each of shape (runs_g, tasks_g, ...)
        One array per group (e.g. one per setup); rows are runs (seeds), the second axis the
        strata (tasks), any trailing axes belong to one run and task (e.g. a visitation grid).
        A 1-D array is ``runs`` values of one task.
    fn : callable
        ``list of arrays (same shapes as groups) -> float``, e.g. the difference of two means.
    n_boot, seed, confidence :
        As :func:`bootstrap_ci`.

    Returns
    -------
    CI
        ``fn(groups)`` and the percentile interval of ``fn`` over resamples in which every group
        and task resamples its own runs with replacement, independently of the others.

    >>> a, b = np.array([1.0, 1.0]), np.array([0.0, 0.0])
    >>> bootstrap_groups([a, b], lambda g: g[0].mean() - g[1].mean())
    CI(estimate=1.0, low=1.0, high=1.0)
    """
    arrays = []
    for g in groups:
        x = np.asarray(g, dtype=np.float64)
        if x.ndim == 1:
            x = x[:, None]
        if x.ndim < 2 or x.shape[0] == 0:
            raise ValueError(f"every group must have shape (runs, tasks, ...), got {x.shape}")
        arrays.append(x)
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    estimate = float(fn(arrays))
    rng = np.random.default_rng(seed)
    stats = np.empty(n_boot)
    for k in range(n_boot):
        resampled = []
        for x in arrays:
            runs, tasks = x.shape[:2]
            idx = rng.integers(0, runs, size=(runs, tasks))
            resampled.append(x[idx, np.arange(tasks)[None, :]])
        stats[k] = fn(resampled)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stats, [alpha, 1 - alpha])
    return CI(estimate, float(low), float(high))


def summarize(scores, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED) -> dict[str, CI]:
    """``{"mean": CI, "iqm": CI}`` of ``scores`` (runs,) or (runs, tasks)."""
    return {
        "mean": bootstrap_ci(scores, mean, n_boot, seed),
        "iqm": bootstrap_ci(scores, iqm, n_boot, seed),
    }


# --------------------------------------------------------------------------- learning curves
@dataclass(frozen=True)
class Curve:
    """A learning curve aggregated over runs and tasks.

    Attributes
    ----------
    steps : ndarray, shape (k,)
        The x values (e.g. ``total_step``) present in every run.
    mean, low, high : ndarray, shape (k,)
        Mean over runs and tasks at each step and its 95% stratified bootstrap interval.
    values : ndarray, shape (runs, k, tasks)
        The raw per-run, per-task values the curve is made of.
    runs : tuple of str
        Names of the runs (in ``values`` order).
    tasks : tuple of str
    """

    steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    values: np.ndarray
    runs: tuple[str, ...]
    tasks: tuple[str, ...]


def _as_float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def learning_curve(
    runs: dict[str, Sequence[dict]] | Sequence[Sequence[dict]],
    y: str = "eval_return",
    x: str = "total_step",
    task: str = "task",
    n_boot: int = DEFAULT_BOOT,
    seed: int = DEFAULT_SEED,
) -> Curve:
    """Aggregate ``metrics.csv`` rows of several runs (seeds) into one curve with a CI band.

    Parameters
    ----------
    runs : dict name -> rows, or a sequence of row lists
        Each run's rows (dicts as read by ``csv.DictReader``; strings are converted). A run is one
        seed; its rows carry one value per (step, task).
    y, x, task : str
        Column names of the value, the step and the task.

    Returns
    -------
    Curve
        At every step that every run reached, the mean over runs and tasks and the stratified
        bootstrap CI (tasks are the strata, runs are resampled within each task). Steps some run
        has not reached (an unfinished run) are dropped, so every point averages the same runs.
    """
    if not isinstance(runs, dict):
        runs = {str(i): r for i, r in enumerate(runs)}
    if not runs:
        raise ValueError("runs is empty: give the rows of at least one run")
    tables = {}
    task_names: list[str] = []
    for name, rows in runs.items():
        table: dict[float, dict[str, float]] = {}
        for row in rows:
            step, value = _as_float(row.get(x)), _as_float(row.get(y))
            if math.isnan(step) or math.isnan(value):
                continue
            t = str(row.get(task, ""))
            if t not in task_names:
                task_names.append(t)
            table.setdefault(step, {})[t] = value
        tables[name] = table
    steps = None
    for table in tables.values():
        full = {s for s, per in table.items() if len(per) == len(task_names)}
        steps = full if steps is None else steps & full
    steps = np.array(sorted(steps or ()), dtype=np.float64)
    names = tuple(runs)
    values = np.array(
        [[[tables[n][s][t] for t in task_names] for s in steps] for n in names], dtype=np.float64
    ).reshape(len(names), len(steps), len(task_names))
    means, lows, highs = (np.empty(len(steps)) for _ in range(3))
    for k in range(len(steps)):
        ci = bootstrap_ci(values[:, k, :], mean, n_boot, seed)
        means[k], lows[k], highs[k] = ci.estimate, ci.low, ci.high
    return Curve(steps, means, lows, highs, values, names, tuple(task_names))


def auc(steps: Iterable[float], values: np.ndarray, until: float | None = None) -> np.ndarray:
    """Normalised area under curves: the trapezoid integral over ``[steps[0], until]`` / its length.

    Parameters
    ----------
    steps : array_like, shape (k,)
    values : ndarray, shape (..., k)
        Curves along the last axis.
    until : float, optional
        Upper end (default: the last step); points after it are dropped, and the curve is linearly
        interpolated at ``until``.

    Returns
    -------
    ndarray, shape (...)
        The mean height of each curve over the interval (in the units of ``values``). With one
        point it is that point's value.

    >>> float(auc([0, 1, 2], np.array([0.0, 1.0, 1.0])))
    0.75
    """
    s = np.asarray(list(steps), dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if s.ndim != 1 or v.shape[-1] != s.size or s.size == 0:
        raise ValueError(f"values must end with an axis of len(steps)={s.size}, got {v.shape}")
    end = s[-1] if until is None else float(until)
    keep = s <= end
    s_in, v_in = s[keep], v[..., keep]
    if s_in.size and s_in[-1] < end and keep.sum() < s.size:
        nxt = np.argmax(~keep)
        frac = (end - s[nxt - 1]) / (s[nxt] - s[nxt - 1])
        tail = v[..., nxt - 1] + frac * (v[..., nxt] - v[..., nxt - 1])
        s_in = np.append(s_in, end)
        v_in = np.concatenate([v_in, tail[..., None]], axis=-1)
    if s_in.size <= 1 or s_in[-1] == s_in[0]:
        return v_in[..., 0] if s_in.size else np.full(v.shape[:-1], np.nan)
    area = np.sum((v_in[..., 1:] + v_in[..., :-1]) / 2 * np.diff(s_in), axis=-1)
    return area / (s_in[-1] - s_in[0])
