"""Making the environments of a run from task specs, and checking they fit together."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from otshare.agents.registry import learner_of
from otshare.config import TaskSpec, TrainConfig
from otshare.errors import UserError
from otshare.seeds import env_seed
from otshare.sharing.labels import Relabel, relabel_spec
from otshare.train.replaylog import ReplayLog

__all__ = ["agent_position", "check_run", "check_spaces", "episode_success", "make_task_env",
           "relabel_of"]


def make_task_env(spec: TaskSpec) -> gym.Env:
    """The environment of a task spec (:func:`otshare.envs.make_env` with its keyword arguments),
    wrapped in a :class:`~otshare.train.replaylog.ReplayLog` (which changes nothing it returns)
    so that a checkpoint can restore it by replay."""
    from otshare.envs import make_env

    return ReplayLog(make_env(spec.env_id, **dict(spec.kwargs)))


def check_spaces(envs: list[gym.Env], labels: list[str]) -> tuple[gym.Space, gym.Space]:
    """The common observation and action spaces; ``ValueError`` naming the first mismatch."""
    obs_space, act_space = envs[0].observation_space, envs[0].action_space
    if not isinstance(act_space, gym.spaces.Discrete):
        raise UserError(f"task {labels[0]!r} has action space {act_space}; otshare needs Discrete")
    if not isinstance(obs_space, gym.spaces.Box):
        raise UserError(
            f"task {labels[0]!r} has observation space {obs_space}; otshare needs a Box "
            "(MiniGrid's dict observation is reduced to its image automatically)"
        )
    for env, label in zip(envs[1:], labels[1:]):
        if env.observation_space != obs_space:
            raise UserError(
                f"tasks {labels[0]!r} and {label!r} have different observation spaces "
                f"({obs_space} vs {env.observation_space}); sharing needs equal spaces"
            )
        if env.action_space != act_space:
            raise UserError(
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


def _is_minigrid(env: gym.Env) -> bool:
    from minigrid.minigrid_env import MiniGridEnv

    return isinstance(env.unwrapped, MiniGridEnv)


def episode_success(env: gym.Env, terminated: bool, reward: float, info: dict) -> float:
    """Whether an episode that just ended was a success: ``info["is_success"]`` where the task
    reports it (the gymnasium-robotics and SB3 convention); for MiniGrid tasks, whether it
    terminated with a positive reward (MiniGrid rewards only an accomplished mission: reaching
    the goal square, or opening the right door); NaN for any other task, where "success" has no
    meaning (a CartPole episode whose pole falls is not one)."""
    if "is_success" in info:
        return float(bool(info["is_success"]))
    if _is_minigrid(env):
        return float(bool(terminated) and reward > 0)
    return float("nan")


def relabel_of(config: TrainConfig) -> Relabel | None:
    """The run's relabelling (``--share-reward relabel``), checked on fresh environments; None
    for the other labels. ``ValueError`` naming a task that cannot relabel."""
    if config.share_reward != "relabel":
        return None
    specs = config.task_specs
    envs = [make_task_env(s) for s in specs]
    infos = [env.reset(seed=env_seed(config.seed, i))[1] for i, env in enumerate(envs)]
    return relabel_spec(envs, [s.label for s in specs], infos)


def check_run(config: TrainConfig) -> None:
    """Raise ``ValueError`` if ``config`` cannot train: an unknown task, tasks whose spaces
    differ (for learners that share), or relabelling asked of a task that cannot (the checks
    ``train`` makes before it writes anything; the JAX platform is checked apart,
    :func:`~otshare.train.platform.check_platform`)."""
    specs = config.task_specs
    envs = [make_task_env(s) for s in specs]
    try:
        if learner_of(config).shares:
            check_spaces(envs, [s.label for s in specs])
        relabel_of(config)
    finally:
        for env in envs:
            env.close()
