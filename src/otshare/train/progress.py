"""A rich progress display for training: steps, latest evaluation returns and share weights."""

from __future__ import annotations

import math

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn


class TrainProgress:
    """Context manager; ``update(step, rows)`` moves the bar and, with rows, refreshes the summary."""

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
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("agent steps"),
                TimeRemainingColumn(),
                TextColumn("{task.fields[summary]}"),
                console=Console(stderr=True),
            )
            self._progress.__enter__()
            self._task = self._progress.add_task("train", total=self.total, completed=self.start,
                                                 summary="")
        return self

    def update(self, step: int, rows: list[dict] | None) -> None:
        if not self.enabled:
            return
        fields = {}
        if rows:
            parts = []
            for r in rows:
                w = r.get("share_weight", math.nan)
                wtxt = "" if w != w else f" w={w:.2f}"
                parts.append(f"{r['task_index']}: R={r['eval_return']:.2f}{wtxt}")
            fields["summary"] = "  ".join(parts)
            self._progress.console.print(
                f"total step {step * len(self.labels)}: " + "  ".join(parts), highlight=False
            )
        self._progress.update(self._task, completed=step, **fields)

    def __exit__(self, *exc):
        if self._progress is not None:
            self._progress.__exit__(*exc)
        return False
