"""The thesis's MiniGrid tasks, registered with gymnasium under the ``OTShare/`` namespace on import.

>>> import gymnasium
>>> import otshare.envs
>>> env = gymnasium.make("OTShare/EmptyRoom-TopLeft-v0")
>>> obs, info = env.reset(seed=0)
>>> obs.shape, env.action_space, info["agent_pos"], info["agent_dir"]
((7, 7, 3), Discrete(3), (3, 3), 3)

Ids and their fixed arguments are in :data:`TASKS`; every id accepts ``obs``, ``actions`` and the
keyword arguments of its room class (see ``docs/envs.md``).
"""

from __future__ import annotations

from typing import Any

import gymnasium

from otshare.envs.make import make_env
from otshare.envs.multicolor import (
    MULTICOLOR_ID,
    MultiColorRoomEnv,
    Task,
    multicolor_tasks,
)
from otshare.envs.rooms import GoalRoomEnv
from otshare.envs.wrappers import wrap_minigrid

__all__ = [
    "TASKS",
    "GoalRoomEnv",
    "MultiColorRoomEnv",
    "Task",
    "make_env",
    "multicolor_tasks",
    "register_envs",
    "registered_ids",
    "wrap_minigrid",
]

NAMESPACE = "OTShare"

TASKS: dict[str, tuple[str, dict[str, Any]]] = {
    f"{NAMESPACE}/EmptyRoom-TopLeft-v0": ("otshare.envs.rooms:make_room", {"goal": "top_left"}),
    f"{NAMESPACE}/EmptyRoom-TopRight-v0": ("otshare.envs.rooms:make_room", {"goal": "top_right"}),
    f"{NAMESPACE}/EmptyRoom-BottomLeft-v0": ("otshare.envs.rooms:make_room", {"goal": "bottom_left"}),
    f"{NAMESPACE}/EmptyRoom-BottomRight-v0": ("otshare.envs.rooms:make_room", {"goal": "bottom_right"}),
    f"{NAMESPACE}/Room-Left-v0": ("otshare.envs.rooms:make_room", {"goal": "left"}),
    f"{NAMESPACE}/Room-Right-v0": ("otshare.envs.rooms:make_room", {"goal": "right"}),
    MULTICOLOR_ID: ("otshare.envs.multicolor:make_multicolor", {}),
}
"""Registered id -> (entry point, fixed keyword arguments)."""


def register_envs() -> None:
    """Register every id of :data:`TASKS` with gymnasium; ids already registered are left alone."""
    for env_id, (entry_point, kwargs) in TASKS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, kwargs=kwargs)


def registered_ids() -> list[str]:
    """Return the ``OTShare/`` ids currently in gymnasium's registry, sorted."""
    return sorted(i for i in gymnasium.registry if i.startswith(f"{NAMESPACE}/"))


register_envs()
