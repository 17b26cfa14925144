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

from otshare.agents.registry import learner_of, restore_states
from otshare.errors import UserError
from otshare.train.run_dir import DamagedFile, RunPaths, load_pickle, read_run_config

__all__ = ["load_learner_state", "load_policy"]


def load_learner_state(run_dir: Path, task_index: int):
    """``(config, state)``: the run's config and the learner state of agent ``task_index``, from
    the last checkpoint of a replay learner's run (the stacked learners, this agent's slice) or
    the task's own file of a rollout learner's. ``FileNotFoundError`` / ``ValueError`` naming
    what is missing."""
    paths = RunPaths(Path(run_dir))
    if not paths.config.is_file():
        raise FileNotFoundError(f"{paths.root} is not a run directory (no config.json)")
    config = read_run_config(paths)
    if not 0 <= task_index < len(config.tasks):
        raise UserError(f"task_index must be in 0..{len(config.tasks) - 1}, got {task_index}")
    if learner_of(config).kind == "rollout":  # each task's state in a file of its own
        path = paths.learner_state(task_index)
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: the run has not finished this task")
        state = load_pickle(path, "the trained state of this task is lost; train the run "
                                  "again to evaluate it")
        return config, jax.tree.map(jnp.asarray, state)
    if not paths.checkpoint.is_file():  # the stacked learners of the last checkpoint
        raise FileNotFoundError(f"{paths.checkpoint} is missing: no evaluation was reached")
    payload = load_pickle(paths.checkpoint, "the trained agents of this run are lost; train "
                                            "it again (or --resume it) to evaluate them")
    if not isinstance(payload, dict) or "learners" not in payload:
        raise DamagedFile(f"{paths.checkpoint} holds no learners: it is not a checkpoint of "
                          "otshare train")
    learners = payload["learners"]
    learners = restore_states(learner_of(config).load(), jax.tree.map(jnp.asarray, learners))
    return config, jax.tree.map(lambda x: x[task_index], learners)


def load_policy(
    run_dir: Path, task_index: int, greedy: bool = False, seed: int = 0
) -> Callable[[np.ndarray], int]:
    """The policy of agent ``task_index`` of a finished (or checkpointed) run.

    Replay learners' runs (SAC) read the learners from ``checkpoint.pkl``, rollout learners' (PPO)
    from ``learner_task<i>.pkl`` (``ppo_task<i>.pkl`` before 0.2). The
    callable samples from the policy with its own seeded key (``greedy=True``: argmax).

    It takes the observation the run trained on: for MiniGrid tasks the 7x7x3 image that
    :func:`otshare.envs.make_env` gives (OTShare ids and stock MiniGrid ids alike). The dict
    observation of a raw MiniGrid env (``gymnasium.make("MiniGrid-...")`` without otshare's
    wrappers) is accepted too: its ``"image"`` is used. Its actions are the run's: the OTShare
    rooms' three navigation actions are MiniGrid's actions 0, 1, 2, so they can drive a raw env.
    """
    config, state = load_learner_state(run_dir, task_index)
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
