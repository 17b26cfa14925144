"""Empty rooms with one green goal: the corner rooms (thesis Fig. 4.3) and left/right rooms (Fig. 4.5).

The agent always starts in the same cell with the same heading (the centre of the room, facing up,
unless told otherwise); only the goal cell differs between tasks. Reaching the goal ends the episode
with MiniGrid's reward ``1 - 0.9 * step_count / max_steps``; otherwise the episode is truncated after
``max_steps`` steps with reward 0.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Goal
from minigrid.minigrid_env import MiniGridEnv

from otshare.envs.wrappers import wrap_minigrid
from otshare.errors import UserError

__all__ = [
    "DEFAULT_SIZE",
    "RELABEL_KEYS",
    "GOALS",
    "MIN_SIZE",
    "UP",
    "GoalRoomEnv",
    "check_room_args",
    "default_start",
    "goal_cell",
    "make_room",
]

GOALS: tuple[str, ...] = ("top_left", "top_right", "bottom_left", "bottom_right", "left", "right")
"""Goal placements: the four interior corners, and the middle of the left / right interior column."""

DEFAULT_SIZE = 7
"""Default side of the room, outer walls included (a 5x5 interior, so the centre cell exists)."""

MIN_SIZE = 5
"""Smallest side for which the centre start differs from every goal cell."""

UP = 3
"""MiniGrid's heading index for "facing up" (0 right, 1 down, 2 left, 3 up)."""

RELABEL_KEYS: tuple[str, ...] = ("agent_pos", "step_count", "goal_color", "moved")
"""The ``info`` entries every OTShare room's ``reward_for`` reads (the same in every room, so that
any rooms can relabel each other's transitions; see :mod:`otshare.sharing.labels`)."""


def goal_reward(reached: np.ndarray, step_count: np.ndarray, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """MiniGrid's goal reward ``1 - 0.9 * step_count / max_steps`` where ``reached``, else 0, and the
    termination flag ``reached``, as float32 arrays."""
    reached = np.asarray(reached, bool)
    # MiniGrid's own expression, operand for operand: 1 - 0.9 * (step_count / max_steps)
    reward = np.where(reached, 1 - 0.9 * (np.asarray(step_count, np.float64) / max_steps), 0.0)
    return reward.astype(np.float32), reached.astype(np.float32)


def goal_cell(goal: str, width: int, height: int) -> tuple[int, int]:
    """Return the ``(x, y)`` cell of a named goal in a walled ``width`` x ``height`` room.

    Parameters
    ----------
    goal : str
        One of :data:`GOALS`.
    width, height : int
        Room size including the outer walls; the interior is ``1..width-2`` x ``1..height-2``.

    Returns
    -------
    tuple of int
        ``(x, y)``, ``x`` the column and ``y`` the row (row 0 at the top).

    Examples
    --------
    >>> goal_cell("bottom_right", 7, 7), goal_cell("left", 7, 7)
    ((5, 5), (1, 3))
    """
    cells = {
        "top_left": (1, 1),
        "top_right": (width - 2, 1),
        "bottom_left": (1, height - 2),
        "bottom_right": (width - 2, height - 2),
        "left": (1, height // 2),
        "right": (width - 2, height // 2),
    }
    if goal not in cells:
        raise UserError(f"goal={goal!r} is not a known goal; allowed: {', '.join(map(repr, GOALS))}")
    return cells[goal]


def default_start(width: int, height: int) -> tuple[int, int]:
    """Return the default start cell: the centre ``(width // 2, height // 2)`` (exact for odd sizes)."""
    return (width // 2, height // 2)


def check_room_args(
    goal: str, size: int, start: tuple[int, int], start_dir: int, max_steps: int
) -> None:
    """``UserError`` naming the first argument of a room (:class:`GoalRoomEnv`) out of range."""
    if not isinstance(size, int) or size < MIN_SIZE:
        raise UserError(
            f"size={size!r} is too small; allowed: an integer >= {MIN_SIZE} (outer walls included, "
            "so the start cell and every goal cell differ)"
        )
    target = goal_cell(goal, size, size)
    x, y = start
    if not (1 <= x <= size - 2 and 1 <= y <= size - 2):
        raise UserError(
            f"agent_start_pos={start!r} is outside the room; allowed: x and y in 1..{size - 2}"
        )
    if (x, y) == target:
        raise UserError(f"agent_start_pos={start!r} is the goal cell of goal={goal!r}; pick another cell")
    if start_dir not in range(4):
        raise UserError(f"agent_start_dir={start_dir!r} is invalid; allowed: 0 right, 1 down, 2 left, 3 up")
    if not isinstance(max_steps, int) or max_steps < 1:
        raise UserError(f"max_steps={max_steps!r} is invalid; allowed: a positive integer")


class GoalRoomEnv(MiniGridEnv):
    """An empty walled square room with one green goal at a named place and a fixed start.

    Parameters
    ----------
    goal : str
        Where the goal is, one of :data:`GOALS`.
    size : int, default 7
        Side of the room including the outer walls (>= 5).
    agent_start_pos : tuple of int, optional
        Start cell ``(x, y)``; default the centre, :func:`default_start`.
    agent_start_dir : int, default 3
        Start heading: 0 right, 1 down, 2 left, 3 up. Facing up makes the left/right and the
        top-left/top-right tasks mirror images of each other (same shortest path length).
    max_steps : int, optional
        Episode length before truncation; default ``4 * size**2`` (MiniGrid's Empty rooms).
    **kwargs
        Passed to ``MiniGridEnv`` (``render_mode``, ``agent_view_size``, ``tile_size``, ...).

    Notes
    -----
    Observations are MiniGrid's dict; the registered ``OTShare/...`` ids wrap this class with
    :func:`otshare.envs.wrappers.wrap_minigrid`. Like ``MiniGrid-Empty-*``, the view sees through
    walls (the rooms have no inner walls; this is MiniGrid's faster path).
    """

    def __init__(
        self,
        goal: str = "bottom_right",
        size: int = DEFAULT_SIZE,
        agent_start_pos: tuple[int, int] | None = None,
        agent_start_dir: int = UP,
        max_steps: int | None = None,
        **kwargs: Any,
    ):
        start = default_start(size, size) if agent_start_pos is None else tuple(agent_start_pos)
        max_steps = 4 * size**2 if max_steps is None and isinstance(size, int) else max_steps
        check_room_args(goal, size, start, agent_start_dir, max_steps)
        self.goal = goal
        self.goal_pos = goal_cell(goal, size, size)
        self.agent_start_pos = start
        self.agent_start_dir = agent_start_dir
        super().__init__(
            mission_space=MissionSpace(mission_func=self._gen_mission),
            grid_size=size,
            see_through_walls=True,
            max_steps=max_steps,
            **kwargs,
        )

    @staticmethod
    def _gen_mission() -> str:
        return "get to the green goal square"

    relabel_keys = RELABEL_KEYS

    def reward_for(self, info_next: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """This room's ``(reward, terminated)`` for steps that ended with the agent at
        ``info_next["agent_pos"]`` after ``info_next["step_count"]`` steps (any room's steps):
        the episode ends, rewarded, exactly when the step moved the agent onto this room's goal
        cell (``info_next["moved"]``), as MiniGrid's forward step into a goal does; a turn while
        standing there (possible in another room, where that cell is no goal) is no reward."""
        pos = np.asarray(info_next["agent_pos"])
        reached = np.all(pos == np.asarray(self.goal_pos, pos.dtype), axis=-1)
        reached &= np.asarray(info_next["moved"]) != 0
        return goal_reward(reached, info_next["step_count"], self.max_steps)

    def _gen_grid(self, width: int, height: int) -> None:
        self.grid = Grid(width, height)
        self.grid.wall_rect(0, 0, width, height)
        self.put_obj(Goal(), *self.goal_pos)
        self.agent_pos = self.agent_start_pos
        self.agent_dir = self.agent_start_dir
        self.mission = self._gen_mission()


def make_room(goal: str, obs: str = "image", actions: str = "navigation", **kwargs: Any) -> gym.Env:
    """Build a :class:`GoalRoomEnv` with otshare's wrappers (the registered ids' entry point).

    Parameters
    ----------
    goal : str
        One of :data:`GOALS`.
    obs, actions : str
        See :func:`otshare.envs.wrappers.wrap_minigrid`.
    **kwargs
        Passed to :class:`GoalRoomEnv`.
    """
    return wrap_minigrid(GoalRoomEnv(goal=goal, **kwargs), obs=obs, actions=actions)
