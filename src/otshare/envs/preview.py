"""See a task before training on it: a frame of the room next to a random policy's visitation."""

from __future__ import annotations

import pathlib
from typing import Any

import gymnasium as gym
from matplotlib.figure import Figure

from otshare.envs import NAMESPACE, registered_ids
from otshare.envs.visitation import draw_heatmap, random_policy, state_visitation
from otshare.errors import UserError

__all__ = ["preview", "resolve_task"]


def resolve_task(task: str) -> str:
    """Return the registered gymnasium id for ``task``: any registered id (ours, MiniGrid's stock
    ones, ...), or an ``OTShare/`` id with its namespace prefix left out.

    Raises
    ------
    ValueError
        If ``task`` is not registered; the message lists the ``OTShare/`` ids.
    """
    for candidate in (task, f"{NAMESPACE}/{task}"):
        if candidate in gym.registry:
            return candidate
    raise UserError(f"task={task!r} is not a registered gymnasium id; e.g. "
                     f"{', '.join(registered_ids())}, or a stock id such as MiniGrid-Empty-5x5-v0")


def preview(task: str, episodes: int, seed: int, out: pathlib.Path, **task_kwargs: Any) -> pathlib.Path:
    """Render ``task`` and a uniform random policy's state visitation into one PNG.

    Parameters
    ----------
    task : str
        Any MiniGrid task ``otshare train`` accepts: an ``OTShare/`` id (the prefix may be left
        out) or a stock MiniGrid id such as ``MiniGrid-LavaGapS7-v0``.
    episodes : int
        Episodes of the random policy, >= 1.
    seed : int
        Seeds the room frame, the first episode and the random policy.
    out : pathlib.Path
        The PNG to write; parent folders are created.
    **task_kwargs
        Passed to ``gymnasium.make`` (e.g. ``size=9``, ``n_goals=4``, ``target_color="blue"``).

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    ValueError
        For an unknown task (the message lists the registered ids), ``episodes < 1``, or invalid
        task arguments.
    """
    from minigrid.minigrid_env import MiniGridEnv

    from otshare.envs.make import make_env

    env_id = resolve_task(task)
    if not isinstance(episodes, int) or episodes < 1:
        raise UserError(f"episodes={episodes!r} is invalid; allowed: an integer >= 1")
    env = make_env(env_id, render_mode="rgb_array", **task_kwargs)
    if not isinstance(env.unwrapped, MiniGridEnv):
        env.close()
        raise UserError(f"task {env_id!r} is not a MiniGrid task: show-task draws grid rooms "
                         "and their state visitation only")
    try:
        env.reset(seed=seed)
        frame = env.render()
        policy = random_policy(env.action_space, seed=seed)
        visitation = state_visitation(env, policy, episodes, seed=seed)
    finally:
        env.close()
    fig = Figure(figsize=(7.0, 3.8), layout="constrained")
    ax_room, ax_heat = fig.subplots(1, 2)
    ax_room.imshow(frame)
    ax_room.set_axis_off()
    label = env_id + (":" + ",".join(f"{k}={v}" for k, v in task_kwargs.items())
                      if task_kwargs else "")
    fig.suptitle(label, fontsize=9)
    image = draw_heatmap(
        ax_heat, visitation,
        f"random policy, {episodes} episodes\nmean return {visitation.episode_returns.mean():.3f}",
    )
    fig.colorbar(image, ax=ax_heat, shrink=0.8)
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out
