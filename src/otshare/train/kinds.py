"""The two kinds of learner the trainer drives (``Learner.kind`` in
:mod:`otshare.agents.registry`), each one object for everything that differs between them: how
a run starts (the checks made before anything is written, and the state it starts from), how a
killed run is taken up again, how what is left of it is trained, and where a task's trained
learner state is read from. Callers (:mod:`otshare.train.loop`, :mod:`otshare.train.policy`)
ask :func:`kind_of` and hold no kind test.

* **replay** learners (SAC, DQN): all tasks side by side in rounds (:mod:`otshare.train.replay`);
  the run state is the checkpoint; a task's learner is its slice of the stacked learners.
* **rollout** learners (PPO): each task alone (:mod:`otshare.train.onpolicy`); each task's
  learner state is a file of its own, written when the task ends.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from otshare.agents.networks import spec_from_spaces
from otshare.agents.registry import learner_of, restore_states
from otshare.envs.jax_rooms import VIEW
from otshare.sharing.labels import Relabel
from otshare.train import checkpoint, run_dir
from otshare.train.buffer import check_fits
from otshare.train.onpolicy import run_rollout
from otshare.train.replay import run_replay
from otshare.train.run_dir import DamagedFile, RunPaths, load_pickle
from otshare.train.state import RunState, init_state, load_state
from otshare.train.tasks import check_run, make_task_env, relabel_of
from otshare.errors import UserError
from otshare.train.writers import Callback

__all__ = ["KINDS", "LearnerKind", "RunStart", "fresh_learner", "kind_of"]


class RunStart(NamedTuple):
    """What a run trains from: the replay learners' run state (None for a rollout learner's
    run), the tasks' labels, and the run's relabelling (None unless ``--share-reward
    relabel``)."""

    state: RunState | None
    labels: list[str]
    relabel: Relabel | None


class LearnerKind(Protocol):
    """What the trainer does differently for one kind of learner."""

    def start(self, config) -> RunStart:
        """Check ``config`` (``ValueError`` naming what cannot train) and give its start."""

    def reopen(self, config, paths: RunPaths, allow_pickle: bool) -> RunStart:
        """The start of a killed run: from its last checkpoint, if it has one."""

    def run(self, config, paths: RunPaths, start: RunStart, progress: bool,
            on_eval: Callback | None) -> list[dict]:
        """Train what is left of the run; every metrics row of the run."""

    def learner_state(self, config, paths: RunPaths, task_index: int,
                      allow_pickle: bool) -> Any:
        """The trained learner state of task ``task_index`` (a state of the learner's module)."""


def fresh_learner(config, task_index: int):
    """A fresh state of the run's learner (its ``init`` on the spaces of task ``task_index``'s
    env, as the run made it): the template a saved state is restored into."""
    learner = learner_of(config)
    env = make_task_env(config.task_specs[task_index])
    try:
        spec = spec_from_spaces(env.observation_space, env.action_space)
    finally:
        env.close()
    return learner.load().init(jax.random.PRNGKey(0), spec, learner.hyper(config))


LOST_AGENTS = ("the trained agents of this run are lost; train it again (or --resume it) to "
               "evaluate them")


class ReplayKind:
    """Replay learners: all tasks side by side (module docstring)."""

    def start(self, config) -> RunStart:
        relabel = relabel_of(config)  # tasks, spaces (init_state) and relabelling checked
        state, labels = init_state(config, relabel)
        return RunStart(state, labels, relabel)

    def reopen(self, config, paths: RunPaths, allow_pickle: bool) -> RunStart:
        if not (paths.checkpoint.exists() or paths.pickled_checkpoint.exists()):
            start = self.start(config)  # killed before the first evaluation: nothing to keep
            for p in (paths.metrics, paths.sharing):
                p.unlink(missing_ok=True)
            return start
        relabel = relabel_of(config)
        state = load_state(paths, config, relabel, allow_pickle)
        run_dir.write_rows(paths.metrics, state.rows, "w")  # the checkpoint's rows: all of them
        run_dir.write_rows(paths.sharing, state.share_rows, "w")
        return RunStart(state, [s.label for s in config.task_specs], relabel)

    def run(self, config, paths: RunPaths, start: RunStart, progress: bool,
            on_eval: Callback | None) -> list[dict]:
        state = start.state
        if state.agent_step < config.agent_steps:
            state = run_replay(config, paths, state, start.labels, progress, on_eval,
                               start.relabel)
        return state.rows

    def learner_state(self, config, paths: RunPaths, task_index: int,
                      allow_pickle: bool) -> Any:
        if paths.checkpoint.is_file():  # the stacked learners of the last checkpoint
            saved = checkpoint.read_state(paths.checkpoint, LOST_AGENTS)
            if "learners" not in saved:
                raise DamagedFile(f"{paths.checkpoint} holds no learners: it is not a "
                                  "checkpoint of otshare train")
            one = fresh_learner(config, task_index)
            template = jax.tree.map(
                lambda x: jnp.zeros((len(config.tasks),) + x.shape, x.dtype), one)
            learners = checkpoint.restore(template, saved["learners"],
                                          f"{paths.checkpoint}: learners")
        elif paths.pickled_checkpoint.is_file():
            payload = load_pickle(paths.pickled_checkpoint, LOST_AGENTS, allow_pickle)
            if not isinstance(payload, dict) or "learners" not in payload:
                raise DamagedFile(f"{paths.pickled_checkpoint} holds no learners: it is not a "
                                  "checkpoint of otshare train")
            learners = payload["learners"]
        else:
            raise FileNotFoundError(f"{paths.checkpoint} is missing: no evaluation was reached")
        module = learner_of(config).load()
        learners = restore_states(module, jax.tree.map(jnp.asarray, learners))
        return jax.tree.map(lambda x: x[task_index], learners)


class RolloutKind:
    """Rollout learners: each task alone (module docstring)."""

    def start(self, config) -> RunStart:
        check_run(config)
        return RunStart(None, [s.label for s in config.task_specs], None)

    def reopen(self, config, paths: RunPaths, allow_pickle: bool) -> RunStart:
        return self.start(config)  # the tasks already trained are skipped (their rows are kept)

    def run(self, config, paths: RunPaths, start: RunStart, progress: bool,
            on_eval: Callback | None) -> list[dict]:
        return run_rollout(config, paths, start.labels, progress)

    def learner_state(self, config, paths: RunPaths, task_index: int,
                      allow_pickle: bool) -> Any:
        path, old = paths.learner_state(task_index), paths.pickled_learner_state(task_index)
        lost = "the trained state of this task is lost; train the run again to evaluate it"
        if path.is_file():
            state = checkpoint.load_tree(path, fresh_learner(config, task_index), lost)
        elif old.is_file():
            state = load_pickle(old, lost, allow_pickle)
        else:
            raise FileNotFoundError(f"{path} is missing: the run has not finished this task")
        return jax.tree.map(jnp.asarray, state)


class FusedKind:
    """Replay learners on the fused path: the rounds of a window compiled into one program
    (:mod:`otshare.train.fused`); its checkpoint holds the stacked learners as the host path's
    does, so a task's learner is read the same way."""

    learner_state = ReplayKind.learner_state

    def start(self, config) -> RunStart:
        from otshare.train.fused.choice import fused_reason

        reason = fused_reason(config)
        if reason is not None:  # asked for by --engine fused
            raise UserError(f"--engine fused cannot train this run: {reason}; use --engine "
                            "auto (the host path where a part has no JAX form)")
        hp = learner_of(config).hyper(config)
        check_fits(len(config.tasks), hp.buffer_size, (VIEW, VIEW, 3), np.uint8)
        return RunStart(None, [s.label for s in config.task_specs], None)

    def reopen(self, config, paths: RunPaths, allow_pickle: bool) -> RunStart:
        from otshare.train.fused.run import fused_settings, load_fused

        if not paths.checkpoint.exists():
            for p in (paths.metrics, paths.sharing):
                p.unlink(missing_ok=True)
            return self.start(config)
        state = load_fused(paths, config, fused_settings(config))
        run_dir.write_rows(paths.metrics, state.rows, "w")
        run_dir.write_rows(paths.sharing, state.share_rows, "w")
        return RunStart(state, [s.label for s in config.task_specs], None)

    def run(self, config, paths: RunPaths, start: RunStart, progress: bool,
            on_eval: Callback | None) -> list[dict]:
        from otshare.train.fused.run import run_fused

        state = start.state
        if state is not None and state.agent_step >= config.agent_steps:
            return state.rows
        return run_fused([config], [paths], [state], progress, on_eval)[0].rows


KINDS: dict[str, LearnerKind] = {"replay": ReplayKind(), "rollout": RolloutKind(),
                                 "fused": FusedKind()}
"""The trainer's object for each ``Learner.kind``, and for replay runs on the fused path."""


def kind_of(config) -> LearnerKind:
    """The kind of ``config``'s learner; a replay learner's run on the fused path where it
    takes it (:func:`otshare.train.fused.run.uses_fused`)."""
    from otshare.train.fused.choice import uses_fused

    kind = learner_of(config).kind
    if kind == "replay" and uses_fused(config):
        return KINDS["fused"]
    return KINDS[kind]
