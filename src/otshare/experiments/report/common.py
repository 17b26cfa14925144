"""What every report shares: loading run directories, the document builder, curves and CIs.

Every name here without an underscore is shared by the report modules. Pure helpers over the
files a run writes (``config.json``, ``metrics.csv``, ``sharing.csv``,
``done.json``); the statistics are :mod:`otshare.experiments.aggregate`'s.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from otshare.experiments import aggregate as agg
from otshare.experiments.report.verdicts import Claim
from otshare.sharing import RULES
from otshare.train.run_dir import RunPaths, is_finished, read_rows

REPORT_FILE = "report.md"
FIG_DIR = "figures"
N_BOOT = 2000
SETUP_COLOURS = {name: entry.colour for name, entry in RULES.items()}
"""Each rule's colour in the figures, from the rule registry."""


def arm_colour(name: str) -> str | None:
    """An arm's colour in the figures: its rule's (:data:`SETUP_COLOURS`), black for the matched
    baseline ``none-Mx``, matplotlib's next colour (None) for any other arm.

    >>> arm_colour("ot"), arm_colour("none-2x"), arm_colour("ot+zero")
    ('tab:blue', 'black', None)
    """
    from otshare.experiments.comparison import matched_times

    try:
        if matched_times(name) is not None:
            return "black"
    except ValueError:  # none-1x and the like: not an arm compare makes
        pass
    return SETUP_COLOURS.get(name)


# --------------------------------------------------------------------------- loading results
@dataclass
class Run:
    """One run directory and what the report needs of it."""

    path: Path
    config: dict
    finished: bool
    metrics: list[dict] = field(default_factory=list)
    sharing: list[dict] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def seed(self) -> int:
        return int(self.config.get("seed", 0))

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(self.config.get("tasks", ()))


def to_float(v) -> float:
    """``float(v)``, NaN for a value that is none (an empty CSV cell, None).

    >>> to_float("0.5"), to_float("")
    (0.5, nan)
    """
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def load_runs(root: Path) -> list[Run]:
    """Every run directory under ``root`` (any depth), sorted by path; finished as
    :func:`otshare.train.run_dir.is_finished` says."""
    runs = []
    for cfg_path in sorted(Path(root).rglob(RunPaths(Path()).config.name)):
        paths = RunPaths(cfg_path.parent)
        try:
            config = json.loads(cfg_path.read_text())
        except json.JSONDecodeError:
            continue
        runs.append(Run(paths.root, config, is_finished(paths.root), read_rows(paths.metrics),
                        read_rows(paths.sharing)))
    return runs



# --------------------------------------------------------------------------- helpers
class Doc:
    """A report being written: its markdown ``lines``, the thesis ``claims`` with their
    verdicts, and the ``data`` that goes to its JSON. With ``quick`` every caption says QUICK
    (:meth:`cap`)."""

    def __init__(self, quick: bool):
        self.quick = quick
        self.lines: list[str] = []
        self.claims: list[Claim] = []
        self.data: dict = {}

    def cap(self, text: str) -> str:
        """``text`` as a caption: labelled QUICK in a quick report."""
        return ("QUICK (reduced seeds and steps): " if self.quick else "") + text

    def add(self, *lines: str) -> None:
        """Append ``lines`` (markdown, one string a line)."""
        self.lines.extend(lines)

    def table(self, header: Sequence[str], rows: Sequence[Sequence], caption: str,
              exact: bool = False) -> None:
        """A table with its caption; ``exact`` (computed, not trained: no seeds or steps to
        reduce) keeps the QUICK label off."""
        self.add(f"*{caption if exact else self.cap(caption)}*", "")
        self.add("| " + " | ".join(header) + " |", "|" + "---|" * len(header))
        for r in rows:
            self.add("| " + " | ".join(str(c) for c in r) + " |")
        self.add("")

    def figure(self, path: Path, root: Path, caption: str) -> None:
        """The image at ``path`` (linked relative to the report's ``root``) and its caption."""
        rel = path.relative_to(root)
        self.add(f"![{self.cap(caption)}]({rel.as_posix()})", "", f"*{self.cap(caption)}*", "")


def save_figure(doc: Doc, fig, root: Path, filename: str, caption: str) -> Path:
    """Lay ``fig`` out, write it as ``root/figures/filename``, close it and add it to ``doc``
    with ``caption``; return its path."""
    plt = pyplot()
    fig.tight_layout()
    path = root / FIG_DIR / filename
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    doc.figure(path, root, caption)
    return path


def fmt(x: float, digits: int = 3) -> str:
    """``x`` with ``digits`` decimals; ``nan`` for a value that is none or NaN.

    >>> fmt(0.12345), fmt(2.0, 1), fmt(float("nan"))
    ('0.123', '2.0', 'nan')
    """
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "nan"
    return f"{x:.{digits}f}"


def pyplot():
    """``matplotlib.pyplot`` on the file-only Agg backend (imported on first use: the command
    line starts without matplotlib)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def curve_of(runs: Sequence[Run], y: str = "eval_return") -> agg.Curve | None:
    """The learning curve of column ``y`` over ``runs`` (:func:`otshare.experiments.aggregate.
    learning_curve`, :data:`N_BOOT` resamples); None when no run has an evaluation yet."""
    rows = {r.name: r.metrics for r in runs if r.metrics}
    if not rows:
        return None
    curve = agg.learning_curve(rows, y=y, n_boot=N_BOOT)
    return curve if curve.steps.size else None


def per_run(curve: agg.Curve, until_frac: float | None = None, last_frac: float | None = None,
            total: float | None = None) -> np.ndarray:
    """(runs, tasks) of the curve's normalised AUC up to a fraction of training, or of the mean
    over the last fraction of the evaluation points."""
    v = np.moveaxis(curve.values, 1, -1)  # (runs, tasks, steps)
    if last_frac is not None:
        k = max(1, int(round(last_frac * curve.steps.size)))
        return v[..., -k:].mean(-1)
    until = None if until_frac is None else until_frac * (total or curve.steps[-1])
    if until is not None and until < curve.steps[0]:
        until = curve.steps[0]
    return agg.auc(curve.steps, v, until)


def diff_ci(a: np.ndarray, b: np.ndarray) -> agg.CI:
    """The stratified bootstrap CI of ``mean(a) - mean(b)`` for two (runs, tasks) arrays
    (:func:`otshare.experiments.aggregate.bootstrap_groups`, :data:`N_BOOT` resamples)."""
    return agg.bootstrap_groups([a, b], lambda g: g[0].mean() - g[1].mean(), N_BOOT)


def plot_curves(ax, curves: dict[str, agg.Curve], title: str, ylabel: str = "eval return"):
    """Draw each arm's mean curve with its CI band on ``ax``, in its colour (:func:`arm_colour`),
    labelled with its number of runs."""
    for name, c in curves.items():
        colour = arm_colour(name)
        ax.plot(c.steps, c.mean, label=f"{name} (n={len(c.runs)})", color=colour)
        ax.fill_between(c.steps, c.low, c.high, alpha=0.25, color=colour)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("total environment steps")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def ci_text(values) -> str:
    """The mean of ``values`` (NaNs left out) with its bootstrap CI, as text; ``-`` for none."""
    values = [v for v in values if not math.isnan(v)]
    if not values:
        return "-"
    return agg.bootstrap_ci(np.array(values), agg.mean, N_BOOT).format()


def header_end(lines: list[str]) -> int:
    """The index of the first section heading (``## ``) of a report's ``lines``, where a
    summary goes after the header; ``len(lines)`` if there is none.

    >>> header_end(["# title", "- date", "## first"])
    2
    """
    for i, line in enumerate(lines):
        if line.startswith("## "):
            return i
    return len(lines)


def jsonable(x):
    """``x`` (nested dicts, lists, NumPy arrays and scalars) as plain JSON values; NaN as None.

    >>> jsonable({1: np.array([0.5, np.nan]), "n": np.int64(3)})
    {'1': [0.5, None], 'n': 3}
    """
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if math.isnan(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x
