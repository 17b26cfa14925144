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
import numpy as np

from otshare.config import TrainConfig, save_config
from otshare.errors import UserError
from otshare.provenance import command_line, machine_info
from otshare.train import run_dir
from otshare.train.kinds import kind_of
from otshare.train.platform import check_platform
from otshare.train.run_dir import RunPaths, read_run_config
from otshare.train.writers import Callback, tensorboard_class

__all__ = ["finish", "resume", "train", "train_seeds"]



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


def train_seeds(configs: list[TrainConfig], outs: list[Path], progress: bool = True) -> list[Path]:
    """Train runs that differ only in their seed as one program (the fused path,
    :func:`otshare.train.fused.run.run_fused`), each into its own folder of ``outs``, as
    :func:`train` would one by one; folders that hold a started run are continued from their
    checkpoints, which must all be at the same step (else train them one by one)."""
    from otshare.agents.registry import learner_of
    from otshare.envs.jax_rooms import VIEW
    from otshare.train.buffer import check_fits
    from otshare.train.fused.choice import uses_fused
    from otshare.train.fused.run import fused_settings, load_fused, run_fused

    started = time.perf_counter()
    check_platform()
    if not all(uses_fused(c) for c in configs):
        raise UserError("train_seeds trains runs on the fused path only; train these one by one")
    all_paths = [RunPaths(Path(o)) for o in outs]
    fresh = [not p.checkpoint.exists() for p in all_paths]  # killed before a checkpoint: anew
    settings = fused_settings(configs[0])
    states = [None if new else load_fused(p, c, settings)
              for c, p, new in zip(configs, all_paths, fresh)]
    steps = {0 if s is None else s.agent_step for s in states}
    if len(steps) > 1:
        raise UserError(f"the runs {', '.join(map(str, outs))} stopped at different steps "
                        f"({sorted(steps)}); continue them one by one (otshare train --resume)")
    hp = learner_of(configs[0]).hyper(configs[0])
    check_fits(len(configs[0].tasks), hp.buffer_size, (VIEW, VIEW, 3), np.uint8,
               copies=len(configs))
    for config, paths, new, state in zip(configs, all_paths, fresh, states):
        kind_of(config).start(config)  # checked before anything is written
        if new:
            paths.root.mkdir(parents=True, exist_ok=True)
            save_config(config, paths.config)
            paths.manifest.write_text(json.dumps(_manifest(config), indent=2) + "\n")
        else:
            run_dir.write_rows(paths.metrics, state.rows, "w")
            run_dir.write_rows(paths.sharing, state.share_rows, "w")
    if any(s is None for s in states):  # one program: every seed from the same step
        states = [None] * len(states)
    if states[0] is None or states[0].agent_step < configs[0].agent_steps:
        states = run_fused(configs, all_paths, states, progress)
    wall = (time.perf_counter() - started) / len(configs)
    labels = [s.label for s in configs[0].task_specs]
    for paths, state in zip(all_paths, states):
        finish(paths, state.rows, labels, progress, wall)
    return [p.root for p in all_paths]
