"""One way to make any task's environment: ``gymnasium.make`` with otshare's conventions."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

__all__ = ["make_env"]


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)``, with MiniGrid's dict observation reduced to its image.

    Our ``OTShare/`` ids already return the uint8 image Box. A stock MiniGrid id (dict observation
    with an ``"image"`` key) gets :func:`~otshare.envs.wrap_minigrid` with the image observation
    and its own seven actions, so its ``info`` carries ``agent_pos`` too. Any other env is
    returned as ``gymnasium.make`` gives it. An unknown id or bad keyword arguments raise
    ``ValueError`` with the registered ``OTShare/`` ids in the message.
    """
    from otshare.envs import registered_ids, wrap_minigrid

    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as err:
        ours = ", ".join(registered_ids())
        raise ValueError(
            f"unknown task id {env_id!r} ({err}); use a registered gymnasium id, e.g. {ours}"
        ) from None
    except TypeError as err:
        raise ValueError(f"task {env_id!r}: bad keyword arguments ({err})") from None
    space = env.observation_space
    if isinstance(space, gym.spaces.Dict) and "image" in space.spaces:
        env = wrap_minigrid(env, obs="image", actions="all")
    return env
