"""Where an evaluation's rows go: the record files, the console, TensorBoard, the user's callback.

Every writer has one method, ``write(rows, share_rows, state)``, called after each evaluation
(once the checkpoint holding those rows is written), and ``close()`` at the end. The trainer
holds a list of them (:func:`make_writers`) and knows no writer by name; a new destination for
metrics is a new class here and one line in :func:`make_writers`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

from otshare.errors import UserError
from otshare.train import run_dir

__all__ = ["Callback", "Writer", "make_writers", "tensorboard_class"]

Callback = Callable[[Any, list[dict]], None]
"""The user's ``on_eval(state, rows)``: called after each evaluation with the run state and the
new metrics rows."""


class Writer(Protocol):
    def write(self, rows: list[dict], share_rows: list[dict], state: Any) -> None: ...

    def close(self) -> None: ...


class RecordWriter:
    """Appends the rows to ``metrics.csv`` and ``sharing.csv`` (flushed, fsynced)."""

    def __init__(self, paths: run_dir.RunPaths):
        self.paths = paths

    def write(self, rows, share_rows, state) -> None:
        run_dir.write_rows(self.paths.metrics, rows, "a")
        run_dir.write_rows(self.paths.sharing, share_rows, "a")

    def close(self) -> None:
        pass


class ProgressWriter:
    """One console line per evaluation, naming every task (:class:`TrainProgress`)."""

    def __init__(self, bar):
        self.bar = bar

    def write(self, rows, share_rows, state) -> None:
        self.bar.update(state.agent_step, rows)

    def close(self) -> None:
        pass


def tensorboard_class():
    """tensorboardX's ``SummaryWriter``; ``ValueError`` saying how to install it."""
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        raise UserError("--tensorboard needs tensorboardX: pip install 'otshare[tensorboard]' "
                         "(or pip install tensorboardX)") from None
    return SummaryWriter


class TensorBoardWriter:
    """One scalar per metric and task (``task/metric``) at the total step of the evaluation."""

    def __init__(self, paths: run_dir.RunPaths):
        self.events = tensorboard_class()(str(paths.tensorboard))

    def write(self, rows, share_rows, state) -> None:
        for row in rows:
            step = int(row["total_step"])
            for name, value in row.items():
                if name in ("task", "task_index", "agent_step", "total_step"):
                    continue
                if isinstance(value, (int, float)) and not math.isnan(float(value)):
                    self.events.add_scalar(f"{row['task']}/{name}", float(value), step)
        self.events.flush()

    def close(self) -> None:
        self.events.close()


class CallbackWriter:
    """The user's ``on_eval(state, rows)``."""

    def __init__(self, on_eval: Callback):
        self.on_eval = on_eval

    def write(self, rows, share_rows, state) -> None:
        self.on_eval(state, rows)

    def close(self) -> None:
        pass


def make_writers(config, paths: run_dir.RunPaths, bar, on_eval: Callback | None) -> list[Writer]:
    """The run's writers, in the order they are called: records, console, TensorBoard, the
    user's callback."""
    writers: list[Writer] = [RecordWriter(paths), ProgressWriter(bar)]
    if config.tensorboard:
        writers.append(TensorBoardWriter(paths))
    if on_eval is not None:
        writers.append(CallbackWriter(on_eval))
    return writers
