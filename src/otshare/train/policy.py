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

from otshare.agents.registry import learner_of
from otshare.errors import UserError
from otshare.train.kinds import kind_of
from otshare.train.run_dir import RunPaths, read_run_config

__all__ = ["load_learner_state", "load_policy"]


def load_learner_state(run_dir: Path, task_index: int, allow_pickle: bool = False):
    """``(config, state)``: the run's config and the learner state of agent ``task_index``, from
    the last checkpoint of a replay learner's run (the stacked learners, this agent's slice) or
    the task's own file of a rollout learner's, restored into a fresh ``init`` of the learner
    (:meth:`otshare.train.kinds.LearnerKind.learner_state`). ``FileNotFoundError`` /
    ``ValueError`` naming what is missing. The pickled files of a folder written by an earlier
    otshare are read only with ``allow_pickle`` (loading a pickle runs whatever code it
    holds)."""
    paths = RunPaths(Path(run_dir))
    if not paths.config.is_file():
        raise FileNotFoundError(f"{paths.root} is not a run directory (no config.json)")
    config = read_run_config(paths)
    if not 0 <= task_index < len(config.tasks):
        raise UserError(f"task_index must be in 0..{len(config.tasks) - 1}, got {task_index}")
    return config, kind_of(config).learner_state(config, paths, task_index, allow_pickle)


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
