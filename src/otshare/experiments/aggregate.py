r"""Statistics over seeds as the field reports them (rliable: Agarwal et al. 2021, "Deep RL at
the edge of the statistical precipice", NeurIPS): mean and interquartile mean with stratified
bootstrap confidence intervals, the probability of improvement, performance profiles.

Pure functions on NumPy arrays (and on the row dictionaries of ``metrics.csv``). Each is the
definition of rliable 1.2.0 (``rliable.metrics``, ``rliable.library``), and the tests compare
them with rliable on test matrices (tests/experiments/test_aggregate.py). They are written here,
vectorised, rather than called from rliable, which brings pandas, seaborn and arch with it and
runs its bootstrap through arch one resample at a time.

Scores are arranged as a matrix ``scores[run, task]``: one row per independent run (seed), one
column per task (a *stratum*). The point estimates pool every entry:

.. math::

    \bar{x} = \frac{1}{RT}\sum_{r,t} x_{rt}, \qquad
    \mathrm{IQM}(x) = \text{mean of the sorted } RT \text{ entries without the lowest and
    highest } \lfloor RT/4 \rfloor,

as ``scipy.stats.trim_mean(x, 0.25, axis=None)`` (rliable's ``aggregate_iqm``). Between two
methods X and Y, the probability of improvement averages over tasks the Mann-Whitney statistic
of each task's runs (:func:`probability_of_improvement`); a performance profile is the share of
runs and tasks scoring above each threshold (:func:`performance_profile`).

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

from otshare.errors import UserError

__all__ = [
    "CI",
    "Curve",
    "Profile",
    "auc",
    "bootstrap_ci",
    "bootstrap_groups",
    "improvement_ci",
    "iqm",
    "learning_curve",
    "mean",
    "performance_profile",
    "probability_of_improvement",
    "profile_ci",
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
        raise UserError(
            f"scores must be a non-empty (runs,) or (runs, tasks) array, got shape {x.shape}"
        )
    if not np.all(np.isfinite(x)):
        raise UserError("scores contains NaN or inf; drop missing runs before aggregating")
    return x


def mean(scores) -> float:
    """Mean of every entry of ``scores`` (runs,) or (runs, tasks).

    >>> mean([[0.0, 1.0], [1.0, 2.0]])
    1.0
    """
    return float(_matrix(scores).mean())


def iqm(scores) -> float:
    """Interquartile mean: the mean of all entries of ``scores`` without the lowest and highest
    ``floor(n / 4)`` of the ``n`` (``scipy.stats.trim_mean(x, 0.25, axis=None)``, rliable's
    ``aggregate_iqm``).

    >>> iqm([1.0, 2.0, 3.0, 4.0])   # middle two: (2 + 3) / 2
    2.5
    >>> iqm([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0])   # middle four: 2, 3, 4, 5
    3.5
    >>> iqm([0.0, 1.0, 2.0, 3.0, 10.0])   # one cut from each end: (1 + 2 + 3) / 3
    2.0
    """
    x = np.sort(_matrix(scores).ravel())
    cut = x.size // 4
    return float(x[cut:x.size - cut].mean())


def _iqm_rows(x: np.ndarray) -> np.ndarray:
    """:func:`iqm` of every resample ``x[b]`` of a (n_boot, runs, tasks) array at once."""
    flat = np.sort(x.reshape(x.shape[0], -1), axis=1)
    cut = flat.shape[1] // 4
    return flat[:, cut:flat.shape[1] - cut].mean(axis=1)


def probability_of_improvement(x, y) -> float:
    r"""The probability that a run of method X scores above a run of Y on the same task,
    averaged over tasks (rliable's ``probability_of_improvement``):

    .. math::

        P(X > Y) = \frac{1}{T}\sum_t \frac{1}{R_x R_y}\sum_{i,j}
        \left([x_{it} > y_{jt}] + \tfrac12 [x_{it} = y_{jt}]\right),

    each task's term the Mann-Whitney U statistic of its runs over ``R_x R_y``.

    Parameters
    ----------
    x, y : array_like, shape (runs_x, tasks) and (runs_y, tasks)
        The methods' scores (a 1-D array is one task); the run counts may differ.

    Examples
    --------
    >>> probability_of_improvement([[1.0], [2.0]], [[0.0], [2.0]])   # (1 + 1 + 0 + 0.5) / 4
    0.625
    """
    a, b = _matrix(x), _matrix(y)
    if a.shape[1] != b.shape[1]:
        raise UserError(f"x and y must have the same tasks (columns), got {a.shape[1]} and "
                         f"{b.shape[1]}")
    return float(_poi(a[None], b[None])[0])


def _poi(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`probability_of_improvement` of every resample pair ``a[k]``, ``b[k]``
    (k, runs, tasks)."""
    diff = a[:, :, None, :] - b[:, None, :, :]  # (k, runs_x, runs_y, tasks)
    wins = (diff > 0).mean(axis=(1, 2)) + 0.5 * (diff == 0).mean(axis=(1, 2))
    return wins.mean(axis=-1)


def performance_profile(scores, taus) -> np.ndarray:
    """The run-score distribution (rliable's ``create_performance_profile`` with
    ``use_score_distribution=True``): for each threshold ``tau`` the share of all entries of
    ``scores`` (runs, tasks) above it.

    >>> performance_profile([[0.0, 0.5], [1.0, 1.0]], [0.0, 0.5, 1.0]).tolist()
    [0.75, 0.5, 0.0]
    """
    x = _matrix(scores)
    return (x.ravel()[None, :] > np.asarray(taus, np.float64)[:, None]).mean(axis=1)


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
        raise UserError(f"n_boot must be >= 1, got {n_boot}")
    if not 0 < confidence < 1:
        raise UserError(f"confidence must be in (0, 1), got {confidence}")
    runs, tasks = x.shape
    estimate = float(statistic(x))
    if runs == 1:
        return CI(estimate, estimate, estimate)
    resampled = _stratified(x, n_boot, np.random.default_rng(seed))  # (n_boot, runs, tasks)
    if statistic is mean:
        stats = resampled.mean(axis=(1, 2))
    elif statistic is iqm:
        stats = _iqm_rows(resampled)
    else:
        stats = np.array([statistic(r) for r in resampled])
    low, high = _percentiles(stats, confidence)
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
            raise UserError(f"every group must have shape (runs, tasks, ...), got {x.shape}")
        arrays.append(x)
    if n_boot < 1:
        raise UserError(f"n_boot must be >= 1, got {n_boot}")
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


def _stratified(x: np.ndarray, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """``n_boot`` stratified resamples of ``x`` (runs, tasks): each task's runs drawn with
    replacement from its own runs; shape (n_boot, runs, tasks)."""
    runs, tasks = x.shape
    idx = rng.integers(0, runs, size=(n_boot, runs, tasks))
    return x[idx, np.arange(tasks)[None, None, :]]


def _percentiles(stats: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stats, [alpha, 1 - alpha], axis=0)
    return low, high


def improvement_ci(x, y, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED,
                   confidence: float = 0.95) -> CI:
    """:func:`probability_of_improvement` of X over Y with its stratified bootstrap percentile
    interval, X's and Y's runs resampled independently within each task (rliable's
    ``StratifiedIndependentBootstrap``)."""
    a, b = _matrix(x), _matrix(y)
    estimate = probability_of_improvement(a, b)
    if a.shape[0] == 1 and b.shape[0] == 1:
        return CI(estimate, estimate, estimate)
    rng = np.random.default_rng(seed)
    stats = np.concatenate([_poi(_stratified(a, k, rng), _stratified(b, k, rng))
                            for k in _chunks(n_boot, a, b)])
    low, high = _percentiles(stats, confidence)
    return CI(estimate, float(low), float(high))


def _chunks(n_boot: int, a: np.ndarray, b: np.ndarray, cells: int = 2_000_000) -> list[int]:
    """Resamples per vectorised batch of :func:`improvement_ci`, so that one batch's pairwise
    array (batch x runs_x x runs_y x tasks) stays near ``cells`` entries."""
    per = max(1, cells // max(1, a.shape[0] * b.shape[0] * a.shape[1]))
    return [min(per, n_boot - k) for k in range(0, n_boot, per)]


@dataclass(frozen=True)
class Profile:
    """A performance profile: at each threshold ``taus[k]`` the share of runs and tasks above it
    (``fraction``) with its stratified bootstrap interval (``low``, ``high``)."""

    taus: np.ndarray
    fraction: np.ndarray
    low: np.ndarray
    high: np.ndarray


def profile_ci(scores, taus, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED,
               confidence: float = 0.95) -> Profile:
    """:func:`performance_profile` of ``scores`` (runs, tasks) at ``taus`` with its pointwise
    stratified bootstrap percentile intervals (rliable's ``create_performance_profile``)."""
    x = _matrix(scores)
    taus = np.asarray(taus, np.float64)
    fraction = performance_profile(x, taus)
    if x.shape[0] == 1:
        return Profile(taus, fraction, fraction.copy(), fraction.copy())
    resampled = _stratified(x, n_boot, np.random.default_rng(seed)).reshape(n_boot, -1)
    stats = (resampled[:, None, :] > taus[None, :, None]).mean(axis=2)  # (n_boot, taus)
    low, high = _percentiles(stats, confidence)
    return Profile(taus, fraction, low, high)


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
        raise UserError("runs is empty: give the rows of at least one run")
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
        raise UserError(f"values must end with an axis of len(steps)={s.size}, got {v.shape}")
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
