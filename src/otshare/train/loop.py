"""The trainer's entry points: :func:`train` a config into a new run folder, :func:`resume` one.

A run is driven by its learner's kind (:func:`otshare.train.kinds.kind_of`): **replay** learners
(SAC, DQN) are trained in rounds, all tasks side by side (:mod:`otshare.train.replay`);
**rollout** learners (PPO) train each task alone (:mod:`otshare.train.onpolicy`).

Environment steps are round-robin, so an n-task run of ``total_steps`` gives each agent
``total_steps // n``. A run killed at any moment resumes from its last checkpoint: the record
files are rewritten from the rows in it, which include every row written before the kill, and
training continues from the exact state: learners, optimiser moments, buffers, the NumPy and JAX
random states, and the environments, brought back by replaying what each recorded
(:mod:`otshare.train.checkpoint`; no pickle), so a resumed run produces the same rows as an
uninterrupted one. A run ends with its figure and then ``done.json``
(:func:`finish`); a run killed between its last checkpoint and that end is finished by
``resume``. The files are :mod:`otshare.train.run_dir`'s.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import jax

from otshare.config import TrainConfig, save_config
from otshare.errors import UserError
from otshare.provenance import command_line, machine_info
from otshare.train import run_dir
from otshare.train.kinds import kind_of
from otshare.train.platform import check_platform
from otshare.train.run_dir import RunPaths, read_run_config
from otshare.train.writers import Callback, tensorboard_class

__all__ = ["finish", "resume", "train"]



def _manifest(config: TrainConfig) -> dict:
    import importlib.metadata as md

    versions = {}
    for pkg in ("otshare", "jax", "jaxlib", "flax", "optax", "numpy", "pot", "gymnasium",
                "minigrid"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    return {
        "seed": config.seed,
        "versions": versions,
        "python": sys.version.split()[0],
        "machine": {**machine_info(), "jax_backend": jax.default_backend(),
                    "jax_devices": [str(d) for d in jax.devices()]},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": command_line(),
    }


# --------------------------------------------------------------------------- the run's end
def finish(paths: RunPaths, rows: list[dict], labels: list[str], progress: bool,
           wall_time_s: float | None = None) -> None:
    """The end of a run: its learning-curve figure, then ``done.json`` (the run is finished, with
    this invocation's ``wall_time_s``); on the console a summary per task and the files
    written."""
    from otshare.train.plots import plot_learning_curve
    from otshare.train.progress import print_summary

    plot_learning_curve(rows, labels, paths.curve, paths.root.name)
    run_dir.mark_finished(paths, **({} if wall_time_s is None else {"wall_time_s": wall_time_s}))
    if progress:
        print_summary(rows, labels, [paths.config, paths.metrics, paths.sharing,
                                     paths.checkpoint, paths.curve, paths.tensorboard])


# --------------------------------------------------------------------------- entry points
def _refuse_existing(paths: RunPaths) -> None:
    if paths.root.exists() and not paths.root.is_dir():
        raise UserError(f"--out {paths.root} is a file; give a directory to create (or an empty one)")
    if paths.checkpoint.exists() or paths.pickled_checkpoint.exists() or paths.metrics.exists():
        if run_dir.is_finished(paths.root):
            raise FileExistsError(f"{paths.root} already holds a finished run; choose another "
                                  f"--out (its results: otshare report {paths.root})")
        raise FileExistsError(
            f"{paths.root} already holds an unfinished run; continue it with "
            f"otshare train --resume {paths.root}, or choose another --out"
        )


def train(config: TrainConfig, out: Path, progress: bool = True,
          on_eval: Callback | None = None, notes: tuple[str, ...] = ()) -> Path:
    """Train ``config`` into the run directory ``out`` (created; must not hold a run already).

    Everything is checked (tasks, spaces, relabelling, TensorBoard's package) before anything is
    written, so a refused run leaves no folder behind. ``notes`` (e.g. which defaults the
    command line chose, and why) go to stderr once the checks have passed, before the run's
    own first line."""
    started = time.perf_counter()
    check_platform()
    if config.tensorboard:
        tensorboard_class()
    paths = RunPaths(Path(out))
    _refuse_existing(paths)
    kind = kind_of(config)
    start = kind.start(config)  # validated before anything is written
    for note in notes:
        print(note, file=sys.stderr, flush=True)
    paths.root.mkdir(parents=True, exist_ok=True)
    save_config(config, paths.config)
    paths.manifest.write_text(json.dumps(_manifest(config), indent=2) + "\n")
    rows = kind.run(config, paths, start, progress, on_eval)
    finish(paths, rows, start.labels, progress, time.perf_counter() - started)
    return paths.root


def resume(run_dir_: Path, progress: bool = True, on_eval: Callback | None = None,
           allow_pickle: bool = False) -> Path:
    """Continue the run in ``run_dir_`` from its last checkpoint (or from the start if it has
    none); a run that reached its last step but was killed before its end is finished. The
    pickled checkpoint of a folder written by an earlier otshare is read only with
    ``allow_pickle`` (loading a pickle runs whatever code it holds)."""
    started = time.perf_counter()
    check_platform()
    paths = RunPaths(Path(run_dir_))
    config = read_run_config(paths)
    kind = kind_of(config)
    start = kind.reopen(config, paths, allow_pickle)
    rows = kind.run(config, paths, start, progress, on_eval)
    finish(paths, rows, start.labels, progress, time.perf_counter() - started)
    return paths.root
