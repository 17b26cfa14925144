"""The multi-colour room (thesis Sec. 4.2.2, Fig. 4.7).

An empty walled room with ``n_goals`` goal squares of distinct colours. Goals and the agent's start
cell and heading are drawn at random on every reset. Only the goal of ``target_color`` ends the
episode, with MiniGrid's reward ``1 - 0.9 * step_count / max_steps``; the other goals can be walked
over and give reward 0. Episodes are truncated after ``max_steps`` (default 200, the thesis horizon).

With ``wrong_goal_ends=True`` (not in the thesis; the ``traps`` suite) a goal of
another colour ends the episode too, with reward 0: the same step into the same square then ends
one task rewarded and another not.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple, SupportsFloat

import gymnasium as gym
import numpy as np
from minigrid.core.constants import COLOR_TO_IDX
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Goal
from minigrid.minigrid_env import MiniGridEnv

from otshare.envs.rooms import RELABEL_KEYS, goal_reward
from otshare.envs.wrappers import wrap_minigrid
from otshare.errors import UserError

__all__ = [
    "DEFAULT_MAX_STEPS",
    "DEFAULT_SIZE",
    "GOAL_COLORS",
    "MAX_GOALS",
    "MIN_GOALS",
    "MULTICOLOR_ID",
    "MultiColorRoomEnv",
    "check_multicolor_args",
    "Task",
    "goal_colors",
    "make_multicolor",
    "min_size",
    "multicolor_tasks",
]

MULTICOLOR_ID = "OTShare/MultiColorRoom-v0"

GOAL_COLORS: tuple[str, ...] = tuple(COLOR_TO_IDX)
"""MiniGrid's six colours in its index order: red, green, blue, purple, yellow, grey. A room with
``n_goals`` goals uses the first ``n_goals`` of them."""

MIN_GOALS, MAX_GOALS = 2, len(GOAL_COLORS)
DEFAULT_SIZE = 8
"""Default side including the outer walls (a 6x6 interior, as ``MiniGrid-Empty-8x8``)."""
DEFAULT_MAX_STEPS = 200
"""The thesis horizon for this task."""


def goal_colors(n_goals: int) -> tuple[str, ...]:
    """Return the colours of the goals of a room with ``n_goals`` goals.

    Examples
    --------
    >>> goal_colors(3)
    ('red', 'green', 'blue')
    """
    if not isinstance(n_goals, int) or not MIN_GOALS <= n_goals <= MAX_GOALS:
        raise UserError(
            f"n_goals={n_goals!r} is invalid; allowed: an integer from {MIN_GOALS} to {MAX_GOALS} "
            f"(MiniGrid has {MAX_GOALS} distinct colours: {', '.join(GOAL_COLORS)})"
        )
    return GOAL_COLORS[:n_goals]


def min_size(n_goals: int) -> int:
    """Return the smallest room side whose interior holds ``n_goals`` goals and the agent.

    The interior of a room of side ``s`` has ``(s - 2)**2`` cells; at least 3x3 is required.

    Examples
    --------
    >>> min_size(2), min_size(6), min_size(6 + 3)
    (5, 5, 6)
    """
    side = 3
    while side * side < n_goals + 1:
        side += 1
    return side + 2


def check_multicolor_args(n_goals: int, target_color: str, size: int, max_steps: int) -> None:
    """``UserError`` naming the first argument of a multi-colour room out of range."""
    colors = goal_colors(n_goals)
    if target_color not in colors:
        allowed = ", ".join(map(repr, colors))
        hint = "" if target_color in GOAL_COLORS else f" (MiniGrid's colours: {', '.join(GOAL_COLORS)})"
        raise UserError(
            f"target_color={target_color!r} is not a goal colour of a room with n_goals={n_goals}; "
            f"allowed: {allowed}{hint}"
        )
    if not isinstance(size, int) or size < min_size(n_goals):
        raise UserError(
            f"size={size!r} is too small for n_goals={n_goals}; allowed: an integer >= "
            f"{min_size(n_goals)} (outer walls included; the interior must hold the goals and the agent)"
        )
    if not isinstance(max_steps, int) or max_steps < 1:
        raise UserError(f"max_steps={max_steps!r} is invalid; allowed: a positive integer")


class MultiColorRoomEnv(MiniGridEnv):
    """A room with ``n_goals`` coloured goals; only the ``target_color`` goal ends the episode.

    Parameters
    ----------
    n_goals : int, default 2
        Number of goals, 2 to 6; their colours are :func:`goal_colors` ``(n_goals)``.
    target_color : str, default "red"
        The colour whose goal gives the reward; one of the room's goal colours.
    size : int, default 8
        Side of the room including the outer walls, at least :func:`min_size` ``(n_goals)``.
    max_steps : int, default 200
        Episode length before truncation.
    wrong_goal_ends : bool, default False
        Whether a goal of another colour ends the episode (reward 0) instead of being walked over.
    **kwargs
        Passed to ``MiniGridEnv`` (``render_mode``, ``agent_view_size``, ...).
    """

    def __init__(
        self,
        n_goals: int = 2,
        target_color: str = "red",
        size: int = DEFAULT_SIZE,
        max_steps: int = DEFAULT_MAX_STEPS,
        wrong_goal_ends: bool = False,
        **kwargs: Any,
    ):
        check_multicolor_args(n_goals, target_color, size, max_steps)
        if not isinstance(wrong_goal_ends, bool):
            raise UserError(f"wrong_goal_ends={wrong_goal_ends!r} is invalid; allowed: True or False")
        self.wrong_goal_ends = wrong_goal_ends
        self.n_goals = n_goals
        self.target_color = target_color
        self.colors = goal_colors(n_goals)
        super().__init__(
            mission_space=MissionSpace(
                mission_func=self._gen_mission, ordered_placeholders=[list(GOAL_COLORS)]
            ),
            grid_size=size,
            see_through_walls=True,
            max_steps=max_steps,
            **kwargs,
        )

    @staticmethod
    def _gen_mission(color: str) -> str:
        return f"get to the {color} goal square"

    def _gen_grid(self, width: int, height: int) -> None:
        self.grid = Grid(width, height)
        self.grid.wall_rect(0, 0, width, height)
        for color in self.colors:
            self.place_obj(Goal(color))
        self.place_agent()
        self.mission = self._gen_mission(self.target_color)

    relabel_keys = RELABEL_KEYS

    def reward_for(self, info_next: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """This room's ``(reward, terminated)`` for steps that ended with the agent on a goal of
        colour index ``info_next["goal_color"]`` (-1: none) after ``info_next["step_count"]``
        steps: the episode ends, rewarded, exactly when the step moved the agent onto a goal of
        ``target_color`` (``info_next["moved"]``), whichever room the step was taken in. A turn
        while standing on such a goal (possible in a room with another target, where that goal
        does not end the episode) is no reward: this room's episode would have ended on entering.
        With ``wrong_goal_ends``, moving onto a goal of any colour ends the episode."""
        color, moved = np.asarray(info_next["goal_color"]), np.asarray(info_next["moved"]) != 0
        reached = (color == COLOR_TO_IDX[self.target_color]) & moved
        reward, terminated = goal_reward(reached, info_next["step_count"], self.max_steps)
        if self.wrong_goal_ends:
            terminated = ((color >= 0) & moved).astype(np.float32)
        return reward, terminated

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """MiniGrid's step, except that a goal of another colour does not reward, and does not
        terminate unless ``wrong_goal_ends``."""
        obs, reward, terminated, truncated, info = super().step(action)
        if terminated:  # only goals terminate in this room, and the agent now stands on one
            cell = self.grid.get(*self.agent_pos)
            if cell.color != self.target_color:
                terminated, reward = self.wrong_goal_ends, 0
        return obs, reward, terminated, truncated, info


def make_multicolor(obs: str = "image", actions: str = "navigation", **kwargs: Any) -> gym.Env:
    """Build a :class:`MultiColorRoomEnv` with otshare's wrappers (the registered id's entry point).

    ``obs`` and ``actions`` are as in :func:`otshare.envs.wrappers.wrap_minigrid`; ``kwargs`` go to
    :class:`MultiColorRoomEnv`.
    """
    return wrap_minigrid(MultiColorRoomEnv(**kwargs), obs=obs, actions=actions)


class Task(NamedTuple):
    """A task to make: ``gymnasium.make(task.env_id, **task.kwargs)``, or ``task.make()``."""

    env_id: str
    kwargs: dict[str, Any]

    def make(self, **overrides: Any) -> gym.Env:
        """Make the environment; ``overrides`` (e.g. ``render_mode``) update ``kwargs``."""
        return gym.make(self.env_id, **{**self.kwargs, **overrides})


def multicolor_tasks(k: int, n_goals: int | None = None, **kwargs: Any) -> list[Task]:
    """Return the multi-colour tasks for ``k`` agents, one target colour each.

    Every task has the same room (``n_goals`` goals, default ``max(k, 2)``); task ``i`` rewards the
    goal of colour ``goal_colors(n_goals)[i]``.

    Parameters
    ----------
    k : int
        Number of agents, 1 to 6, at most ``n_goals``.
    n_goals : int, optional
        Goals in the room; default ``max(k, 2)`` (the thesis runs 2, 4 and 6 agents).
    **kwargs
        Further :class:`MultiColorRoomEnv` / :func:`make_multicolor` arguments, shared by all tasks.

    Returns
    -------
    list of Task
        ``[Task("OTShare/MultiColorRoom-v0", {"n_goals": ..., "target_color": ..., **kwargs}), ...]``.

    Examples
    --------
    >>> [t.kwargs["target_color"] for t in multicolor_tasks(3)]
    ['red', 'green', 'blue']
    """
    n_goals = max(k, MIN_GOALS) if n_goals is None and isinstance(k, int) else n_goals
    colors = goal_colors(n_goals)
    if not isinstance(k, int) or not 1 <= k <= len(colors):
        raise UserError(f"k={k!r} is invalid; allowed: an integer from 1 to n_goals={n_goals}")
    if "target_color" in kwargs:
        raise UserError("target_color is set per task by multicolor_tasks; do not pass it")
    tasks = [Task(MULTICOLOR_ID, {"n_goals": n_goals, "target_color": c, **kwargs}) for c in colors[:k]]
    size, max_steps = kwargs.get("size", DEFAULT_SIZE), kwargs.get("max_steps", DEFAULT_MAX_STEPS)
    check_multicolor_args(n_goals, colors[0], size, max_steps)  # fail here, not at make time
    return tasks
