"""Making the environments of a run from task specs, and checking they fit together."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from otshare.config import TaskSpec

__all__ = ["make_task_env", "check_spaces", "agent_position"]


def make_task_env(spec: TaskSpec) -> gym.Env:
    """``gymnasium.make(spec.env_id, **spec.kwargs)`` with MiniGrid's dict observation reduced.

    Our ``OTShare/`` ids already return the uint8 image Box. A stock MiniGrid id (dict observation
    with an ``"image"`` key) gets otshare's wrappers with the image observation and its own seven
    actions, so its ``info`` carries ``agent_pos`` too. Any other env is used as it is.
    """
    import otshare.envs  # noqa: F401  (registers the OTShare/ ids)
    from otshare.envs import wrap_minigrid

    try:
        env = gym.make(spec.env_id, **dict(spec.kwargs))
    except gym.error.Error as err:
        ours = ", ".join(otshare.envs.registered_ids())
        raise ValueError(
            f"unknown task id {spec.env_id!r} ({err}); use a registered gymnasium id, e.g. {ours}"
        ) from None
    except TypeError as err:
        raise ValueError(f"task {spec.label!r}: bad keyword arguments ({err})") from None
    space = env.observation_space
    if isinstance(space, gym.spaces.Dict) and "image" in space.spaces:
        env = wrap_minigrid(env, obs="image", actions="all")
    return env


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
