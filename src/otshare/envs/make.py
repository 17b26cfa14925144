"""One way to make any task's environment: ``gymnasium.make`` with otshare's conventions."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from otshare.errors import UserError

__all__ = ["make_env"]


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)``, with MiniGrid's dict observation reduced to its image.

    Our ``OTShare/`` ids already return the uint8 image Box. A stock MiniGrid id (dict observation
    with an ``"image"`` key) gets :func:`~otshare.envs.wrap_minigrid` with the image observation
    and its own seven actions, so its ``info`` carries ``agent_pos`` too. Any other env is
    returned as ``gymnasium.make`` gives it. An unknown id or bad keyword arguments (ones the
    task's constructor does not take, or refuses) raise :class:`~otshare.errors.UserError` (a
    ``ValueError``) naming them, an unknown id with the registered ``OTShare/`` ids.
    """
    from otshare.envs import registered_ids, wrap_minigrid

    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as err:
        ours = ", ".join(registered_ids())
        raise UserError(
            f"unknown task id {env_id!r} ({err}); use a registered gymnasium id, e.g. {ours}"
        ) from None
    except TypeError as err:
        raise UserError(f"task {env_id!r}: bad keyword arguments ({err})") from None
    except Exception as err:  # noqa: BLE001 - the task's own check of its arguments
        if not kwargs:  # the task fails as registered: not a mistake in the command
            raise
        given = ",".join(f"{k}={v}" for k, v in kwargs.items())
        raise UserError(f"task {env_id!r} refuses the arguments {given} ({type(err).__name__}"
                        f"{': ' + str(err) if str(err) else ''}); change them") from None
    space = env.observation_space
    if isinstance(space, gym.spaces.Dict) and "image" in space.spaces:
        env = wrap_minigrid(env, obs="image", actions="all")
    return env
