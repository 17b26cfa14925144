"""Observation and action options shared by every otshare task.

A registered ``OTShare/...`` id returns a raw MiniGrid room wrapped as follows (innermost first)::

    room (MiniGridEnv, dict observation, 7 actions)
      -> FullyObsWrapper          only with obs="full"
      -> ImgObsWrapper            always: the observation is the uint8 image Box
      -> NavigationActions        only with actions="navigation" (the default)
      -> AgentStateInfo           always: info["agent_pos"], ["agent_dir"], ["step_count"], ["goal_color"], ["moved"]

The two observation wrappers are MiniGrid's own; the raw room classes stay plain ``MiniGridEnv``
subclasses, so every other MiniGrid wrapper (RGB images, one-hot, ...) can be applied to them instead.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
from gymnasium import spaces
from minigrid.core.constants import COLOR_TO_IDX
from minigrid.core.world_object import Goal
from minigrid.minigrid_env import MiniGridEnv
from minigrid.wrappers import FullyObsWrapper, ImgObsWrapper

from otshare.errors import UserError

__all__ = [
    "ACTION_SETS",
    "OBS_MODES",
    "AgentStateInfo",
    "NavigationActions",
    "agent_state",
    "wrap_minigrid",
]

OBS_MODES: tuple[str, ...] = ("image", "full")
"""``"image"``: the agent's egocentric ``agent_view_size`` x ``agent_view_size`` x 3 view (7x7x3);
``"full"``: the whole ``width`` x ``height`` x 3 grid encoding with the agent drawn in
(MiniGrid's ``FullyObsWrapper``)."""

ACTION_SETS: tuple[str, ...] = ("navigation", "all")
"""``"navigation"``: ``Discrete(3)`` = turn left (0), turn right (1), forward (2);
``"all"``: MiniGrid's seven actions (adds pickup, drop, toggle, done, which do nothing in our rooms)."""

N_NAVIGATION_ACTIONS = 3


def agent_state(env: gym.Env) -> dict[str, Any]:
    """Return the agent's cell and heading of a (possibly wrapped) MiniGrid environment.

    Parameters
    ----------
    env : gymnasium.Env
        Any environment whose ``unwrapped`` is a ``MiniGridEnv`` that has been reset.

    Returns
    -------
    dict
        ``{"agent_pos": (x, y), "agent_dir": d, "step_count": t, "goal_color": c}`` as plain
        ints; ``x`` is the column, ``y`` the row (row 0 at the top), ``d`` is 0 right, 1 down,
        2 left, 3 up (MiniGrid's convention), ``t`` the steps taken in the episode, ``c`` the
        colour index (``minigrid.core.constants.COLOR_TO_IDX``) of the goal square the agent
        stands on, or -1 if it stands on none. The last two are what the rooms' reward functions
        read to relabel other tasks' transitions (``otshare.sharing.labels``).
    """
    return _state(env.unwrapped)


def _state(base: MiniGridEnv) -> dict[str, Any]:
    x, y = base.agent_pos
    cell = base.grid.get(int(x), int(y))
    goal = COLOR_TO_IDX[cell.color] if isinstance(cell, Goal) else -1
    return {"agent_pos": (int(x), int(y)), "agent_dir": int(base.agent_dir),
            "step_count": int(base.step_count), "goal_color": goal}


class NavigationActions(gym.Wrapper):
    """Restrict a MiniGrid environment to its three navigation actions.

    MiniGrid numbers left, right and forward 0, 1 and 2, so actions pass through unchanged; the
    wrapper narrows ``action_space`` to ``Discrete(3)`` and rejects any other action.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.action_space = spaces.Discrete(N_NAVIGATION_ACTIONS)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if not 0 <= action < N_NAVIGATION_ACTIONS:
            raise UserError(
                f"action={action!r} is not a navigation action; allowed: 0 (left), 1 (right), "
                "2 (forward). Make the task with actions='all' for MiniGrid's seven actions."
            )
        return self.env.step(action)


class AgentStateInfo(gym.Wrapper):
    """Add the agent's cell, heading, step count and goal colour to ``info`` on ``reset`` and
    every ``step``, and ``info["moved"]``: 1 if this step took the agent to another cell, else 0
    (0 on ``reset``).

    See :func:`agent_state` for the other keys and their conventions. ``moved`` is what tells a
    step that *enters* a goal square (MiniGrid ends the episode there) from a turn, or a bump
    into a wall, while already standing on one (possible on goals that do not end the episode,
    such as the other colours of the multi-colour room); the rooms' reward functions need it.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._base = env.unwrapped  # looked up once: this runs on every step

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, **_state(self._base), "moved": 0}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        x, y = self._base.agent_pos
        obs, reward, terminated, truncated, info = self.env.step(action)
        state = _state(self._base)
        moved = int(state["agent_pos"] != (int(x), int(y)))
        return obs, reward, terminated, truncated, {**info, **state, "moved": moved}


def wrap_minigrid(env: MiniGridEnv | gym.Env, obs: str = "image", actions: str = "navigation") -> gym.Env:
    """Give a MiniGrid environment otshare's observation, action and info conventions.

    Parameters
    ----------
    env : MiniGridEnv or gymnasium.Env
        A raw MiniGrid environment (dict observations), possibly already wrapped.
    obs : {"image", "full"}
        ``"image"`` (default): the egocentric view, ``Box(0, 255, (7, 7, 3), uint8)`` for the default
        ``agent_view_size=7``; ``"full"``: the full grid, ``Box(0, 255, (width, height, 3), uint8)``.
        Each cell is MiniGrid's ``(object, colour, state)`` encoding.
    actions : {"navigation", "all"}
        ``"navigation"`` (default): ``Discrete(3)``; ``"all"``: MiniGrid's ``Discrete(7)``.

    Returns
    -------
    gymnasium.Env
        The wrapped environment; ``info`` carries ``agent_pos`` and ``agent_dir``.

    Raises
    ------
    ValueError
        If ``obs`` or ``actions`` is not one of the allowed values.
    """
    if obs not in OBS_MODES:
        raise UserError(f"obs={obs!r} is not supported; allowed: {', '.join(map(repr, OBS_MODES))}")
    if actions not in ACTION_SETS:
        raise UserError(
            f"actions={actions!r} is not supported; allowed: {', '.join(map(repr, ACTION_SETS))}"
        )
    if obs == "full":
        env = FullyObsWrapper(env)
    env = ImgObsWrapper(env)
    if actions == "navigation":
        env = NavigationActions(env)
    return AgentStateInfo(env)
