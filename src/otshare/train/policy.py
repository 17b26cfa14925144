"""Trained policies of a run directory as plain callables ``obs -> action``.

Used to roll out trained agents, e.g. for state-visitation heatmaps
(:func:`otshare.envs.visitation.state_visitation`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from otshare.agents.networks import spec_from_spaces
from otshare.agents.registry import learner_of, restore_states
from otshare.errors import UserError
from otshare.train import checkpoint
from otshare.train.run_dir import DamagedFile, RunPaths, load_pickle, read_run_config
from otshare.train.tasks import make_task_env

__all__ = ["load_learner_state", "load_policy"]


def _fresh_learner(config, task_index: int):
    """A fresh state of the run's learner (its ``init`` on the spaces of task ``task_index``'s
    env, as the run made it): the template a saved state is restored into."""
    learner = learner_of(config)
    env = make_task_env(config.task_specs[task_index])
    try:
        spec = spec_from_spaces(env.observation_space, env.action_space)
    finally:
        env.close()
    return learner.load().init(jax.random.PRNGKey(0), spec, learner.hyper(config))


def load_learner_state(run_dir: Path, task_index: int, allow_pickle: bool = False):
    """``(config, state)``: the run's config and the learner state of agent ``task_index``, from
    the last checkpoint of a replay learner's run (the stacked learners, this agent's slice) or
    the task's own file of a rollout learner's, restored into a fresh ``init`` of the learner.
    ``FileNotFoundError`` / ``ValueError`` naming what is missing. The pickled files of a
    folder written by an earlier otshare are read only with ``allow_pickle`` (loading a pickle
    runs whatever code it holds)."""
    paths = RunPaths(Path(run_dir))
    if not paths.config.is_file():
        raise FileNotFoundError(f"{paths.root} is not a run directory (no config.json)")
    config = read_run_config(paths)
    if not 0 <= task_index < len(config.tasks):
        raise UserError(f"task_index must be in 0..{len(config.tasks) - 1}, got {task_index}")
    if learner_of(config).kind == "rollout":  # each task's state in a file of its own
        path, old = paths.learner_state(task_index), paths.pickled_learner_state(task_index)
        lost = "the trained state of this task is lost; train the run again to evaluate it"
        if path.is_file():
            state = checkpoint.load_tree(path, _fresh_learner(config, task_index), lost)
        elif old.is_file():
            state = load_pickle(old, lost, allow_pickle)
        else:
            raise FileNotFoundError(f"{path} is missing: the run has not finished this task")
        return config, jax.tree.map(jnp.asarray, state)
    lost = ("the trained agents of this run are lost; train it again (or --resume it) to "
            "evaluate them")
    if paths.checkpoint.is_file():  # the stacked learners of the last checkpoint
        saved = checkpoint.read_state(paths.checkpoint, lost)
        if "learners" not in saved:
            raise DamagedFile(f"{paths.checkpoint} holds no learners: it is not a checkpoint "
                              "of otshare train")
        one = _fresh_learner(config, task_index)
        template = jax.tree.map(lambda x: jnp.zeros((len(config.tasks),) + x.shape, x.dtype),
                                one)
        learners = checkpoint.restore(template, saved["learners"],
                                      f"{paths.checkpoint}: learners")
    elif paths.pickled_checkpoint.is_file():
        payload = load_pickle(paths.pickled_checkpoint, lost, allow_pickle)
        if not isinstance(payload, dict) or "learners" not in payload:
            raise DamagedFile(f"{paths.pickled_checkpoint} holds no learners: it is not a "
                              "checkpoint of otshare train")
        learners = payload["learners"]
    else:
        raise FileNotFoundError(f"{paths.checkpoint} is missing: no evaluation was reached")
    learners = restore_states(learner_of(config).load(), jax.tree.map(jnp.asarray, learners))
    return config, jax.tree.map(lambda x: x[task_index], learners)


def load_policy(
    run_dir: Path, task_index: int, greedy: bool = False, seed: int = 0,
    allow_pickle: bool = False,
) -> Callable[[np.ndarray], int]:
    """The policy of agent ``task_index`` of a finished (or checkpointed) run.

    Replay learners' runs (SAC) read the learners from ``checkpoint.msgpack``, rollout
    learners' (PPO) from ``learner_task<i>.msgpack`` (:func:`load_learner_state`; the pickled
    files of an earlier otshare only with ``allow_pickle``). The callable samples from the
    policy with its own seeded key (``greedy=True``: argmax).

    It takes the observation the run trained on: for MiniGrid tasks the 7x7x3 image that
    :func:`otshare.envs.make_env` gives (OTShare ids and stock MiniGrid ids alike). The dict
    observation of a raw MiniGrid env (``gymnasium.make("MiniGrid-...")`` without otshare's
    wrappers) is accepted too: its ``"image"`` is used. Its actions are the run's: the OTShare
    rooms' three navigation actions are MiniGrid's actions 0, 1, 2, so they can drive a raw env.
    """
    config, state = load_learner_state(run_dir, task_index, allow_pickle)
    key = [jax.random.PRNGKey(seed)]
    greedy_flag = jnp.asarray(greedy)
    module = learner_of(config).load()

    def act(obs, key_):
        return module.act(state, jnp.asarray(obs), key_, greedy_flag)

    def policy(obs) -> int:
        if isinstance(obs, dict):
            if "image" not in obs:
                raise UserError(f"a dict observation needs an 'image' entry (MiniGrid's); got "
                                 f"{sorted(obs)}: wrap the env with otshare.envs.make_env")
            obs = obs["image"]
        key[0], sub = jax.random.split(key[0])
        return int(act(obs, sub))

    return policy
