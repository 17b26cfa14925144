"""The learning-curve figure of one run (written into the run folder when a run ends, and by
the report of a single run)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

__all__ = ["TARGET_COLOURS", "plot_learning_curve", "task_styles"]

TARGET_COLOURS: dict[str, str] = {"red": "tab:red", "green": "tab:green", "blue": "tab:blue",
                                  "purple": "tab:purple", "yellow": "gold", "grey": "tab:gray"}
"""The line colour of a task whose ``target_color`` is MiniGrid's colour of that name."""
NEUTRAL: tuple[str, ...] = ("black", "tab:brown", "tab:olive", "tab:cyan", "tab:pink")
"""Line colours of tasks without a target colour, when some task of the figure has one (so no
line takes a colour that names another task's target)."""
LINESTYLES: tuple[str, ...] = ("-", "--", ":", "-.")


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _target(task: str) -> str | None:
    from otshare.config import parse_task

    try:
        return dict(parse_task(task).kwargs).get("target_color")
    except ValueError:
        return None


def task_styles(tasks: Sequence[str]) -> list[dict]:
    """The line style of each task: its target colour (:data:`TARGET_COLOURS`) when the task
    names a ``target_color``; else matplotlib's default colours, or neutral ones
    (:data:`NEUTRAL`) when another task names a target. Tasks of one colour differ by line style.

    >>> [s["color"] for s in task_styles(["OTShare/MultiColorRoom-v0:n_goals=2,target_color=red",
    ...                                   "OTShare/MultiColorRoom-v0:n_goals=2,target_color=green"])]
    ['tab:red', 'tab:green']
    """
    targets = [_target(t) for t in tasks]
    named = any(c in TARGET_COLOURS for c in targets)
    free = iter(NEUTRAL if named else [f"C{i % 10}" for i in range(len(tasks))])
    styles, used = [], {}
    for c in targets:
        colour = TARGET_COLOURS.get(c) if c else None
        colour = colour or next(free, "tab:gray")
        k = used.get(colour, 0)
        used[colour] = k + 1
        styles.append({"color": colour, "linestyle": LINESTYLES[k % len(LINESTYLES)]})
    return styles


def plot_learning_curve(rows: Sequence[dict], tasks: Sequence[str], path: Path,
                        title: str = "") -> Path:
    """Evaluation return per task against total environment steps, from metrics rows; each task
    in its own target colour (:func:`task_styles`)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for t, style in zip(tasks, task_styles(tasks)):
        pts = [(_f(r.get("total_step")), _f(r.get("eval_return"))) for r in rows
               if r.get("task") == t]
        if pts:
            ax.plot(*zip(*pts), marker=".", label=t.replace("OTShare/", ""), **style)
    ax.set_xlabel("total environment steps")
    ax.set_ylabel("eval return")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
