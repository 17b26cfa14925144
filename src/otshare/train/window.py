"""The logging window: what a run sums between two evaluations, and the record rows built from it.

Between two evaluations the trainer adds every self update's metrics, every finished training
episode and every share decision to a :class:`Window`; at the evaluation, :func:`window_rows`
turns it into one ``metrics.csv`` row per task and one ``sharing.csv`` row per (receiver, other
task) pair (columns: :mod:`otshare.train.run_dir`), and a new window starts.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np

__all__ = ["PairSums", "Window", "window_rows"]


@dataclasses.dataclass
class PairSums:
    """Sums over a window's share decisions from one task to one receiver."""

    weight: float = 0.0
    d_self: float = 0.0
    d_share: float = 0.0
    updates: int = 0

    def add(self, weight: float, d_self: float, d_share: float) -> None:
        self.weight += weight
        self.d_self += d_self
        self.d_share += d_share
        self.updates += 1


@dataclasses.dataclass
class Window:
    """Sums over the current logging window, per task (and per task pair for sharing)."""

    n_tasks: int
    metric_sums: dict = dataclasses.field(default_factory=dict)
    updates: np.ndarray = None
    share: dict = dataclasses.field(default_factory=dict)  # (receiver, other) -> PairSums
    episode_returns: list = None
    episode_successes: list = None
    started: float = 0.0
    steps: int = 0

    def __post_init__(self):
        self.updates = np.zeros(self.n_tasks)
        self.episode_returns = [[] for _ in range(self.n_tasks)]
        self.episode_successes = [[] for _ in range(self.n_tasks)]

    def add_metrics(self, metrics: dict) -> None:
        """One self update of every task: its metrics (arrays of shape (n_tasks,))."""
        for name, value in metrics.items():
            sums = self.metric_sums.setdefault(name, np.zeros(self.n_tasks))
            sums += np.asarray(value, np.float64)
        self.updates += 1

    def add_share(self, receiver: int, other: int, weight: float, d_self: float,
                  d_share: float) -> None:
        self.share.setdefault((receiver, other), PairSums()).add(weight, d_self, d_share)


def new_window(n_tasks: int) -> Window:
    return Window(n_tasks, started=time.perf_counter())


def _mean(pairs: Sequence[PairSums], field: str) -> float:
    count = sum(p.updates for p in pairs)
    return sum(getattr(p, field) for p in pairs) / count if count else float("nan")


def window_rows(window: Window, agent_step: int, elapsed: float, labels: Sequence[str],
                metric_names: Sequence[str], eval_return, eval_success
                ) -> tuple[list[dict], list[dict]]:
    """The ``metrics.csv`` rows (one per task) and ``sharing.csv`` rows (one per pair) of a
    window ending at ``agent_step``; ``elapsed`` is the run's training time so far.

    A task's ``share_weight``, ``d_self`` and ``d_share`` are the means over every share update
    *it received* in the window (from any other task); NaN where it received none."""
    n = len(labels)
    elapsed_window = max(time.perf_counter() - window.started, 1e-9)
    rows = []
    for i in range(n):
        received = [v for (receiver, _), v in window.share.items() if receiver == i]
        rets, succ = window.episode_returns[i], window.episode_successes[i]
        row = {
            "task": labels[i],
            "task_index": i,
            "agent_step": agent_step,
            "total_step": agent_step * n,
            "eval_return": float(eval_return[i]),
            "eval_success": float(eval_success[i]),
            "share_weight": _mean(received, "weight"),
            "d_self": _mean(received, "d_self"),
            "d_share": _mean(received, "d_share"),
            "train_return": float(np.mean(rets)) if rets else float("nan"),
            "train_success": float(np.mean(succ)) if succ else float("nan"),  # NaN: undefined
            "train_episodes": len(rets),
        }
        for name in metric_names:  # every row has every column, updates or not
            sums = window.metric_sums.get(name)
            row[name] = float(sums[i] / window.updates[i]) if window.updates[i] else float("nan")
        row["env_steps_per_s"] = window.steps * n / elapsed_window
        row["wall_time_s"] = elapsed
        rows.append(row)
    share_rows = [
        {
            "total_step": agent_step * n,
            "agent_step": agent_step,
            "task": labels[i],
            "other": labels[j],
            "share_weight": v.weight / v.updates,
            "d_self": v.d_self / v.updates,
            "d_share": v.d_share / v.updates,
            "updates": v.updates,
        }
        for (i, j), v in sorted(window.share.items())
    ]
    return rows, share_rows
