"""What a training run tells its user: an opening line, progress with an ETA and the latest
evaluation of each task (by name), and a summary table with the files written at the end."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

__all__ = ["TrainProgress", "describe", "short_task", "summary_rows", "print_summary"]


def short_task(label: str, abbreviate: bool = False) -> str:
    """A task as shown in progress lines and report tables: without the ``OTShare/`` and
    ``MiniGrid-`` prefixes (``abbreviate``: the multi-colour room as ``MC``)."""
    label = label.replace("OTShare/", "").replace("MiniGrid-", "")
    return label.replace("MultiColorRoom-v0:", "MC:") if abbreviate else label


def describe(config, out: Path, resumed_at: int | None = None) -> str:
    """The opening line of a run: tasks, rule, labels, learner, seed, steps, output folder."""
    from otshare.agents.registry import learner_of

    n = len(config.tasks)
    learner = learner_of(config)
    described = learner.describe(learner.hyper(config))
    if not learner.shares:
        rule = "no sharing"
    else:
        rule = f"sharing {config.sharing}"
        if config.sharing != "none":
            rule += f", {config.share_reward} rewards, partner {config.share_with}"
            if config.share_update == "mixed":
                rule += ", shared rows mixed into each update's batch"
    tasks = ", ".join(short_task(t) for t in config.tasks)
    start = "" if resumed_at is None else f", resumed at agent step {resumed_at}"
    return (f"otshare train: {n} task{'s' * (n > 1)} ({tasks}); {rule}; {described}; seed "
            f"{config.seed}; {config.total_steps} steps ({config.agent_steps} per task){start}; "
            f"writing to {out}")


def _value(x, digits: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


class TrainProgress:
    """Context manager; ``update(step, rows)`` moves the bar and, with rows (an evaluation),
    prints one line naming every task with its return, success and share weight."""

    def __init__(self, total: int, labels: list[str], enabled: bool = True, start: int = 0):
        self.enabled = enabled
        self.labels = labels
        self.total = total
        self.start = start
        self._progress = None

    def __enter__(self):
        if self.enabled:
            self._progress = Progress(
                TextColumn("[bold]train[/]"),
                BarColumn(bar_width=24),
                MofNCompleteColumn(),
                TextColumn("agent steps"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self._progress.__enter__()
            self._task = self._progress.add_task("train", total=self.total, completed=self.start)
        return self

    def print(self, text: str) -> None:
        if self.enabled:
            self._progress.console.print(text, highlight=False, soft_wrap=True)

    def update(self, step: int, rows: list[dict] | None) -> None:
        if not self.enabled:
            return
        if rows:
            parts = []
            for r in rows:
                w = r.get("share_weight", math.nan)
                part = (f"{short_task(r['task'])} R {r['eval_return']:.2f} "
                        f"success {_value(r.get('eval_success'))}")
                if not (isinstance(w, float) and math.isnan(w)):
                    part += f" w {w:.2f}"
                parts.append(part)
            self.print(f"step {step}/{self.total}: " + "; ".join(parts))
        self._progress.update(self._task, completed=step)

    def __exit__(self, *exc):
        if self._progress is not None:
            self._progress.__exit__(*exc)
        return False


def summary_rows(rows: Sequence[dict], labels: Sequence[str]) -> list[dict]:
    """Per task: the last evaluation's return and success, and the mean share weight over all
    logged windows (NaN where the task never learned from shared data)."""
    out = []
    for label in labels:
        mine = [r for r in rows if r.get("task") == label]
        if not mine:
            continue
        weights = [float(r["share_weight"]) for r in mine
                   if r.get("share_weight") is not None and not math.isnan(float(r["share_weight"]))]
        out.append({"task": label, "agent_step": mine[-1].get("agent_step"),
                    "eval_return": float(mine[-1]["eval_return"]),
                    "eval_success": float(mine[-1].get("eval_success", math.nan)),
                    "share_weight": sum(weights) / len(weights) if weights else math.nan})
    return out


def print_summary(rows: Sequence[dict], labels: Sequence[str], files: Sequence[Path]) -> None:
    """The end of a run on stderr: a table per task and the paths written."""
    from rich.table import Table

    table = Table(title="last evaluation", title_justify="left")
    for col in ("task", "eval return", "success", "mean share weight"):
        table.add_column(col, justify="left" if col == "task" else "right")
    for r in summary_rows(rows, labels):
        table.add_row(r["task"], _value(r["eval_return"], 3), _value(r["eval_success"]),
                      _value(r["share_weight"]))
    console = Console(stderr=True)
    console.print(table)
    console.print("wrote: " + ", ".join(str(f) for f in files if Path(f).exists()),
                  highlight=False, soft_wrap=True)
