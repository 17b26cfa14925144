"""The run folder: every file name of a run, its record files' schema, the checkpoint, and the one
definition of a finished run.

Everything that reads or writes a run folder (the trainer, the sweep runner, ``otshare report``,
:func:`otshare.train.load_policy`) goes through this module; no other module spells a file name.

Layout of a run folder::

    config.json          the resolved TrainConfig (otshare.config.save_config)
    manifest.json        versions, seed, machine, command line, start time
    metrics.csv          one row per task per evaluation (METRICS_COLUMNS, then the learner's
                         metric names, then TIMING_COLUMNS)
    sharing.csv          one row per (receiver, other task) pair per evaluation (SHARE_COLUMNS)
    checkpoint.msgpack   the whole run state at the last evaluation (replay learners), with no
                         pickle: arrays and plain values (:mod:`otshare.train.checkpoint`)
    learner_task<i>.msgpack  the trained state of task i (rollout learners)
    learning_curve.png   the figure, written when the run ends
    tensorboard/         TensorBoard events (--tensorboard)
    done.json            written last: the run is finished (see :func:`is_finished`)
    log.txt              stdout and stderr of a run started by the sweep runner

Folders written before checkpoints were pickle-free hold ``checkpoint.pkl`` and
``learner_task<i>.pkl`` (``ppo_task<i>.pkl`` before 0.2) instead; they are read only when the
caller allows pickles (:func:`load_pickle`), since loading a pickle runs whatever code it holds.

A run is *finished* when ``done.json`` exists, and only then. The trainer writes it as the last
step of a run, after the figure, so a run killed after its last checkpoint but before its end
is unfinished, and ``otshare train --resume`` finishes it. The sweep runner adds its own fields
(name, wall time of the invocation, post-processing done) to the same file.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import pickle  # only to read the pickled files of older folders, when allowed
import time
from pathlib import Path
from typing import Any, NamedTuple

from otshare.errors import UserError

__all__ = ["METRICS_COLUMNS", "PICKLED_VERSION", "ROLLOUT_COLUMNS", "SHARE_COLUMNS",
           "TIMING_COLUMNS", "DamagedFile", "RunPaths", "RunStatus", "is_finished", "load_pickle",
           "load_pickled_checkpoint", "mark_finished", "read_done", "read_rows",
           "read_run_config", "reached_step", "run_status", "write_atomic", "write_rows"]

PICKLED_VERSION = 3
"""The version of the last pickled checkpoints (``checkpoint.pkl``), the only one
:func:`load_pickled_checkpoint` reads."""

METRICS_COLUMNS: tuple[str, ...] = (
    "task", "task_index", "agent_step", "total_step", "eval_return", "eval_success",
    "share_weight", "d_self", "d_share", "train_return", "train_success", "train_episodes")
"""The first columns of ``metrics.csv`` of a replay learner's run; the learner's own metrics
(``METRIC_NAMES`` of its module, means over the window's self updates) and
:data:`TIMING_COLUMNS` follow."""
TIMING_COLUMNS: tuple[str, ...] = ("env_steps_per_s", "wall_time_s")
"""The last columns of ``metrics.csv``: the only values that differ between two equal runs."""
ROLLOUT_COLUMNS: tuple[str, ...] = (
    "task", "task_index", "agent_step", "total_step", "eval_return", "eval_success",
    "share_weight", "train_return", "wall_time_s")
"""``metrics.csv`` of a rollout learner's run (each task alone): one row per task at its end."""
SHARE_COLUMNS: tuple[str, ...] = (
    "total_step", "agent_step", "task", "other", "share_weight", "d_self", "d_share", "updates")
"""``sharing.csv``: per evaluation window and (receiver ``task``, ``other`` task) pair, the mean
weight and distances of the window's share updates from ``other`` to ``task``."""


@dataclasses.dataclass(frozen=True)
class RunPaths:
    """Files of a run folder."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def config(self) -> Path:
        return self.root / "config.json"

    @property
    def manifest(self) -> Path:
        return self.root / "manifest.json"

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.csv"

    @property
    def sharing(self) -> Path:
        return self.root / "sharing.csv"

    @property
    def checkpoint(self) -> Path:
        """The run state at the last evaluation (replay learners; no pickle)."""
        return self.root / "checkpoint.msgpack"

    @property
    def pickled_checkpoint(self) -> Path:
        """The checkpoint of a folder written before checkpoints were pickle-free."""
        return self.root / "checkpoint.pkl"

    @property
    def curve(self) -> Path:
        """The learning-curve figure, written when the run ends."""
        return self.root / "learning_curve.png"

    @property
    def tensorboard(self) -> Path:
        """TensorBoard event files (``--tensorboard``)."""
        return self.root / "tensorboard"

    @property
    def done(self) -> Path:
        """Written last: the run is finished."""
        return self.root / "done.json"

    @property
    def log(self) -> Path:
        """stdout and stderr of a run the sweep runner started."""
        return self.root / "log.txt"

    def learner_state(self, task_index: int) -> Path:
        """The trained state of one task of a rollout learner's run (each task alone)."""
        return self.root / f"learner_task{task_index}.msgpack"

    def pickled_learner_state(self, task_index: int) -> Path:
        """:meth:`learner_state` in a folder written before it was pickle-free
        (``ppo_task<i>.pkl`` before 0.2)."""
        new = self.root / f"learner_task{task_index}.pkl"
        old = self.root / f"ppo_task{task_index}.pkl"  # the name before 0.2
        return old if old.is_file() and not new.is_file() else new

    def started(self) -> bool:
        """Whether a run was started here (its config and a checkpoint or metrics)."""
        return self.config.is_file() and (self.checkpoint.exists() or self.metrics.exists()
                                          or self.pickled_checkpoint.exists())


# --------------------------------------------------------------------------- record files
def read_rows(path: Path) -> list[dict]:
    """The rows of a record file (``metrics.csv``, ``sharing.csv``) as dicts of strings; [] if
    the file is missing or empty."""
    path = Path(path)
    if not path.is_file() or path.stat().st_size == 0:
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def write_rows(path: Path, rows: list[dict], mode: str) -> None:
    """Append (``mode="a"``) or rewrite (``"w"``) ``rows``, flushed and fsynced, so that a killed
    run loses nothing already written. The header is written when the file starts."""
    if not rows:
        if mode == "w":
            path.write_text("")
        return
    new = mode == "w" or not path.exists() or path.stat().st_size == 0
    with path.open(mode, newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        if new:
            writer.writeheader()
        writer.writerows(rows)
        fh.flush()
        os.fsync(fh.fileno())


def read_run_config(paths: RunPaths):
    """The config of a run folder; ``ValueError`` / ``FileNotFoundError`` naming the file. A
    config without ``engine`` (written before the fused path) ran on the host: ``python``."""
    from otshare.config import config_from_dict, saved_before_engine

    if not paths.config.is_file():
        raise FileNotFoundError(
            f"{paths.root} is not a run directory (no config.json); give the --out of an earlier run"
        )
    try:
        data = json.loads(paths.config.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"{paths.config} is damaged ({err}); it is the run's saved config, "
                         "so the run cannot be continued: train again into another --out") from None
    return config_from_dict(saved_before_engine(data), str(paths.config))


# --------------------------------------------------------------------------- finished
def is_finished(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a finished run: its ``done.json`` exists (module docstring)."""
    return RunPaths(Path(run_dir)).done.is_file()


class RunStatus(NamedTuple):
    """How far the run in a folder got: ``agent_step`` of ``total`` (per agent), and whether it
    is finished (:func:`is_finished`; a run can reach its last step and not be finished yet, if
    it was killed before its end)."""

    agent_step: int
    total: int
    finished: bool


def reached_step(rows: list[dict], n_tasks: int) -> int:
    """The agent step every task has reached by the rows of ``metrics.csv``: over the tasks, the
    least of each task's largest ``agent_step`` (0 for a task with no row yet). A replay
    learner writes every task's row at each evaluation, a rollout learner one row per task at
    its end, so one definition serves both.

    >>> reached_step([{"task_index": "0", "agent_step": "500"}], 2)
    0
    >>> rows = [{"task_index": i, "agent_step": s} for i in ("0", "1") for s in ("50", "90")]
    >>> reached_step(rows, 2)
    90
    """
    best = [0] * n_tasks
    for r in rows:
        i, step = r.get("task_index"), r.get("agent_step")
        if i in (None, "") or step in (None, ""):
            continue
        k = int(float(i))
        if 0 <= k < n_tasks:
            best[k] = max(best[k], int(float(step)))
    return min(best, default=0)


def run_status(run_dir: Path) -> RunStatus:
    """The progress of the run in ``run_dir`` as its ``config.json``, ``metrics.csv`` and
    ``done.json`` tell (a resume starts from the last checkpoint, written with the last rows)."""
    paths = RunPaths(Path(run_dir))
    config = read_run_config(paths)
    step = reached_step(read_rows(paths.metrics), len(config.tasks))
    return RunStatus(step, config.agent_steps, is_finished(paths.root))


def read_done(run_dir: Path) -> dict:
    """The fields of ``done.json`` ({} if missing or unreadable)."""
    try:
        data = json.loads(RunPaths(Path(run_dir)).done.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def mark_finished(paths: RunPaths, **fields: Any) -> None:
    """Write (or add ``fields`` to) ``done.json``; the first write records when."""
    data = read_done(paths.root)
    data.setdefault("finished", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    data.update(fields)
    tmp = paths.done.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, paths.done)


# --------------------------------------------------------------------------- checkpoint
def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename); the previous file
    stays whole if writing fails, and the temporary file is removed."""
    tmp = path.with_suffix(".tmp")
    try:
        with tmp.open("wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:  # a full disk, Ctrl-C: no half-written file left behind
        tmp.unlink(missing_ok=True)
        raise


class DamagedFile(UserError):
    """A run folder's checkpoint or learner file that cannot be read back (truncated,
    overwritten, or written by other code); its message says what to do."""


def load_pickle(path: Path, what_to_do: str, allow_pickle: bool) -> Any:
    """The object pickled at ``path`` (a file of a folder written before checkpoints were
    pickle-free), read only if ``allow_pickle``: otherwise :class:`~otshare.errors.UserError`
    saying why and how to allow it. :class:`DamagedFile` naming the file, the error and
    ``what_to_do`` if it cannot be read back."""
    if not allow_pickle:
        raise UserError(f"{path} is a pickle (written by an earlier otshare); loading a pickle "
                        "runs whatever code it holds, so it is not read by default: if this "
                        "folder is trusted, --allow-pickle reads it (allow_pickle=True)")
    try:
        with Path(path).open("rb") as fh:
            return pickle.load(fh)
    except (AttributeError, ImportError) as err:  # e.g. a rule state class that has moved
        raise DamagedFile(f"{path} holds a class this otshare no longer has ({err}); "
                          f"{what_to_do}") from None
    except (pickle.UnpicklingError, EOFError, IndexError, ValueError, TypeError, KeyError,
            OSError) as err:
        raise DamagedFile(f"{path} is damaged ({type(err).__name__}: {err}); "
                          f"{what_to_do}") from None


def load_pickled_checkpoint(paths: RunPaths, allow_pickle: bool) -> dict:
    """The payload (a dict of the run state's fields) of a folder's ``checkpoint.pkl``, read
    with :func:`load_pickle`; ``UserError`` saying what to do if it is damaged or from another
    version."""
    payload = load_pickle(
        paths.pickled_checkpoint,
        "metrics.csv keeps every row written so far. To go on, delete "
        f"{paths.pickled_checkpoint.name} and run --resume again (it restarts {paths.root} from "
        "the start and rewrites metrics.csv), or keep this folder and train into another --out",
        allow_pickle)
    if not isinstance(payload, dict) or payload.pop("version", None) != PICKLED_VERSION:
        raise UserError(f"{paths.pickled_checkpoint} was written by another otshare version; "
                        f"train into another --out (or delete {paths.pickled_checkpoint.name} to "
                        "restart this run)")
    return payload
