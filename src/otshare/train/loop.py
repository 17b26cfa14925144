"""The trainer's entry points: :func:`train` a config into a new run folder, :func:`resume` one.

A run is driven by its learner's kind (:mod:`otshare.agents.registry`):

* **replay** learners (SAC) are trained in rounds, all tasks side by side
  (:func:`run_replay`): each round is :func:`otshare.train.round.play_round` (act, store, self
  update, rule, reward label, share update, window); every ``eval_every`` agent steps the agents
  are evaluated (:func:`otshare.train.evaluation.evaluate`), one metrics row per task is built
  from the window (:func:`otshare.train.window.window_rows`), a checkpoint holding the whole run
  state and those rows is written atomically, and then the rows go to the writers
  (:mod:`otshare.train.writers`: the record files, the console, TensorBoard, the user's callback);
* **rollout** learners (PPO) train each task alone (:mod:`otshare.train.onpolicy`).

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

from otshare.agents.registry import learner_of
from otshare.config import TrainConfig, save_config
from otshare.errors import UserError
from otshare.provenance import command_line, machine_info
from otshare.seeds import env_seed
from otshare.sharing import rule_of
from otshare.sharing.labels import Relabel, relabel_spec
from otshare.train import run_dir
from otshare.train.evaluation import evaluate
from otshare.train.onpolicy import run_rollout
from otshare.train.platform import check_platform
from otshare.train.round import RoundContext, play_round
from otshare.train.run_dir import RunPaths, RunStatus, read_run_config, run_status
from otshare.train.steps import overlap_rule, replay_steps
from otshare.train.state import RunState, init_state, load_state, save_state
from otshare.train.tasks import check_spaces, make_task_env
from otshare.train.window import Window, new_window, window_rows
from otshare.train.writers import Callback, make_writers, tensorboard_class

__all__ = ["RunPaths", "RunState", "RunStatus", "Window", "check_run", "evaluate", "finish",
           "read_run_config", "resume", "run_replay", "run_status", "train"]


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


def relabel_of(config: TrainConfig) -> Relabel | None:
    """The run's relabelling (``--share-reward relabel``), checked on fresh environments; None
    for the other labels. ``ValueError`` naming a task that cannot relabel."""
    if config.share_reward != "relabel":
        return None
    specs = config.task_specs
    envs = [make_task_env(s) for s in specs]
    infos = [env.reset(seed=env_seed(config.seed, i))[1] for i, env in enumerate(envs)]
    return relabel_spec(envs, [s.label for s in specs], infos)


def check_run(config: TrainConfig) -> None:
    """Raise ``ValueError`` if ``config`` cannot train: an unknown task, tasks whose spaces
    differ (for learners that share), or relabelling asked of a task that cannot (the checks
    ``train`` makes before it writes anything; the JAX platform is checked apart,
    :func:`~otshare.train.platform.check_platform`)."""
    specs = config.task_specs
    envs = [make_task_env(s) for s in specs]
    try:
        if learner_of(config).shares:
            check_spaces(envs, [s.label for s in specs])
        relabel_of(config)
    finally:
        for env in envs:
            env.close()


# --------------------------------------------------------------------------- replay learners
def round_context(config: TrainConfig, relabel: Relabel | None, n_actions: int) -> RoundContext:
    """What every round of a replay learner's run uses (:class:`RoundContext`)."""
    learner = learner_of(config)
    module = learner.load()
    return RoundContext(
        learner=module, steps=replay_steps(module), hp=learner.hyper(config),
        rule=rule_of(config), groups=np.asarray(config.group_ids),
        share_reward=config.share_reward, share_with=config.share_with, relabel=relabel,
        overlap=overlap_rule(), n_actions=n_actions, share_update=config.share_update)


def _evaluation(state: RunState, config: TrainConfig, labels: list[str],
                metric_names) -> tuple[list[dict], list[dict]]:
    """Evaluate, build the window's rows, keep them in the state, start a new window."""
    eval_ret, eval_succ = evaluate(state.learners, config)
    rows, share_rows = window_rows(state.window, state.agent_step, state.elapsed, labels,
                                   metric_names, eval_ret, eval_succ)
    state.rows.extend(rows)
    state.share_rows.extend(share_rows)
    state.window = new_window(len(labels))
    return rows, share_rows


def run_replay(config: TrainConfig, paths: RunPaths, state: RunState, labels: list[str],
               progress: bool, on_eval: Callback | None, relabel: Relabel | None) -> RunState:
    """Rounds until every agent has ``config.agent_steps`` steps: evaluation, checkpoint and
    writers every ``eval_every`` agent steps (module docstring)."""
    # NumPy's BLAS (the sliced projections) otherwise starts threads that spin against XLA's on
    # the same cores: whole runs were 6-7x slower on a loaded 2-core machine (benchmarks/NOTES.md).
    from threadpoolctl import threadpool_limits

    from otshare.train.progress import TrainProgress, describe

    ctx = round_context(config, relabel, state.envs[0].action_space.n)
    total = config.agent_steps
    with TrainProgress(total, labels, enabled=progress, start=state.agent_step) as bar, \
            threadpool_limits(limits=1, user_api="blas"):
        writers = make_writers(config, paths, bar, on_eval)
        try:
            bar.print(describe(config, paths.root, state.agent_step or None))
            while state.agent_step < total:
                t0 = time.perf_counter()
                play_round(state, ctx)
                state.elapsed += time.perf_counter() - t0
                if state.agent_step % config.eval_every == 0 or state.agent_step == total:
                    rows, share_rows = _evaluation(state, config, labels,
                                                   ctx.learner.METRIC_NAMES)
                    save_state(paths, state)  # the checkpoint holds the rows before they go out
                    for writer in writers:
                        writer.write(rows, share_rows, state)
                elif state.agent_step % 100 < state.streams:
                    bar.update(state.agent_step, None)
        finally:
            for writer in writers:
                writer.close()
    return state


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
    if paths.checkpoint.exists() or paths.metrics.exists():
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
    labels = [s.label for s in config.task_specs]
    replay = learner_of(config).kind == "replay"
    state = relabel = None
    if replay:  # validated (tasks, spaces, relabelling) before anything is written
        relabel = relabel_of(config)
        state, labels = init_state(config, relabel)
    else:
        check_run(config)
    for note in notes:
        print(note, file=sys.stderr, flush=True)
    paths.root.mkdir(parents=True, exist_ok=True)
    save_config(config, paths.config)
    paths.manifest.write_text(json.dumps(_manifest(config), indent=2) + "\n")
    _run(config, paths, state, labels, progress, on_eval, relabel, started)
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
    labels = [s.label for s in config.task_specs]
    state = relabel = None
    if learner_of(config).kind == "replay":
        relabel = relabel_of(config)
        if not (paths.checkpoint.exists() or paths.pickled_checkpoint.exists()):
            # killed before the first evaluation: nothing to keep
            state, labels = init_state(config, relabel)
            for p in (paths.metrics, paths.sharing):
                p.unlink(missing_ok=True)
        else:
            state = load_state(paths, config, relabel, allow_pickle)
            run_dir.write_rows(paths.metrics, state.rows, "w")
            run_dir.write_rows(paths.sharing, state.share_rows, "w")
    _run(config, paths, state, labels, progress, on_eval, relabel, started)
    return paths.root


def _run(config: TrainConfig, paths: RunPaths, state: RunState | None, labels: list[str],
         progress: bool, on_eval: Callback | None, relabel: Relabel | None,
         started: float) -> None:
    """Train what is left of the run, then :func:`finish` it (``started``: this invocation's
    ``time.perf_counter()`` at its start)."""
    if state is None:  # a rollout learner: each task alone
        rows = run_rollout(config, paths, labels, progress)
    else:
        if state.agent_step < config.agent_steps:
            state = run_replay(config, paths, state, labels, progress, on_eval, relabel)
        rows = state.rows
    finish(paths, rows, labels, progress, time.perf_counter() - started)
