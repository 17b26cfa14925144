"""Making the environments of a run from task specs, and checking they fit together."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from otshare.config import TaskSpec

__all__ = ["make_task_env", "check_spaces", "agent_position"]


def make_task_env(spec: TaskSpec) -> gym.Env:
    """The environment of a task spec (:func:`otshare.envs.make_env` with its keyword arguments)."""
    from otshare.envs import make_env

    return make_env(spec.env_id, **dict(spec.kwargs))


def check_spaces(envs: list[gym.Env], labels: list[str]) -> tuple[gym.Space, gym.Space]:
    """The common observation and action spaces; ``ValueError`` naming the first mismatch."""
    obs_space, act_space = envs[0].observation_space, envs[0].action_space
    if not isinstance(act_space, gym.spaces.Discrete):
        raise ValueError(f"task {labels[0]!r} has action space {act_space}; otshare needs Discrete")
    if not isinstance(obs_space, gym.spaces.Box):
        raise ValueError(
            f"task {labels[0]!r} has observation space {obs_space}; otshare needs a Box "
            "(MiniGrid's dict observation is reduced to its image automatically)"
        )
    for env, label in zip(envs[1:], labels[1:]):
        if env.observation_space != obs_space:
            raise ValueError(
                f"tasks {labels[0]!r} and {label!r} have different observation spaces "
                f"({obs_space} vs {env.observation_space}); sharing needs equal spaces"
            )
        if env.action_space != act_space:
            raise ValueError(
                f"tasks {labels[0]!r} and {label!r} have different action spaces "
                f"({act_space} vs {env.action_space}); e.g. OTShare rooms use 3 navigation "
                "actions by default, stock MiniGrid 7 (make ours with actions=all)"
            )
    return obs_space, act_space


def agent_position(info: dict) -> np.ndarray:
    """The agent's cell from ``info["agent_pos"]``; NaN where the task does not report one."""
    pos = info.get("agent_pos")
    if pos is None:
        return np.full(2, np.nan, np.float32)
    return np.asarray(pos, np.float32)
