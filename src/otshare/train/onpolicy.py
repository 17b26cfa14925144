"""The trainer of rollout (on-policy) learners: each task trained alone, no sharing.

For every task of the run: collect ``num_steps`` transitions with the current policy on the host
(gymnasium env, one jitted ``act_step`` per env step), update on the rollout (jitted ``update``),
repeat until the task's budget; then save the task's learner state
(:meth:`otshare.train.run_dir.RunPaths.learner_state`, with no pickle:
:func:`otshare.train.checkpoint.save_tree`), evaluate it
(:func:`otshare.train.evaluation.evaluate_task`) and append its one ``metrics.csv`` row
(:data:`otshare.train.run_dir.ROLLOUT_COLUMNS`). A resumed run skips the tasks whose row is
written. The learner's module provides ``init``, ``act``, ``act_step``, ``Rollout``, ``update``.
"""

from __future__ import annotations

import math
import sys
import time
from types import ModuleType

import jax
import numpy as np

from otshare.agents.networks import spec_from_env
from otshare.agents.registry import learner_of
from otshare.errors import UserError
from otshare.seeds import env_seed
from otshare.train import checkpoint, run_dir
from otshare.train.evaluation import evaluate_task
from otshare.train.tasks import make_task_env

__all__ = ["DEFAULT_STEPS", "run_rollout", "tasks_done", "train_task"]

DEFAULT_STEPS = 100_000
"""Environment steps of :func:`train_task` when none are given (thesis Table 4.2)."""


def train_task(learner: ModuleType, env_id_or_env, hp, seed: int = 0,
               total_steps: int | None = None) -> tuple[object, list[dict[str, float]]]:
    """Train a rollout learner on one task: host-side gymnasium env, jitted policy step and
    update.

    Parameters
    ----------
    learner : module
        The learner's functions (e.g. :mod:`otshare.agents.ppo`).
    env_id_or_env : str or gymnasium.Env
        A registered id (made with :func:`otshare.envs.make_env`) or an env with a Box
        observation and Discrete action space. An env passed in is reset with ``seed`` but not
        closed.
    hp : the learner's hyper-parameters (e.g. ``PPOConfig``)
    seed : int
        Seeds the parameters, the policy's samples and the env's first reset.
    total_steps : int, optional
        Environment steps; default 100000 (thesis Table 4.2). Rounded down to whole rollouts
        (at least one).

    Returns
    -------
    state : the learner's state
    history : list of dict
        One row per update: ``global_step``, ``episodes`` (finished in that rollout),
        ``episode_return`` and ``episode_length`` (their means, NaN if none finished) and the
        update's metrics as floats.
    """
    total_steps = DEFAULT_STEPS if total_steps is None else int(total_steps)
    if total_steps <= 0:
        raise UserError(f"total_steps must be > 0, got {total_steps}")
    if isinstance(env_id_or_env, str):
        from otshare.envs import make_env

        env = make_env(env_id_or_env)
    else:
        env = env_id_or_env
    spec = spec_from_env(env)
    num_updates = max(1, total_steps // hp.num_steps)
    horizon = hp.num_steps

    key = jax.random.key(seed)
    key, init_key = jax.random.split(key)
    state = learner.init(init_key, spec, hp)
    obs, _ = env.reset(seed=seed)
    obs_buf = np.zeros((horizon,) + spec.obs_shape, env.observation_space.dtype)
    next_obs_buf = np.zeros_like(obs_buf)
    action_buf = np.zeros(horizon, np.int32)
    log_prob_buf = np.zeros(horizon, np.float32)
    value_buf = np.zeros(horizon, np.float32)
    reward_buf = np.zeros(horizon, np.float32)
    terminated_buf = np.zeros(horizon, np.float32)
    truncated_buf = np.zeros(horizon, np.float32)
    episode_return, episode_length = 0.0, 0
    history: list[dict[str, float]] = []
    global_step = 0

    for _ in range(num_updates):
        key, rollout_key, update_key = jax.random.split(key, 3)
        finished_returns, finished_lengths = [], []
        for t in range(horizon):
            action, log_prob, value = learner.act_step(state, obs, rollout_key, t)
            a = int(action)
            next_obs, reward, terminated, truncated, _ = env.step(a)
            obs_buf[t], next_obs_buf[t], action_buf[t] = obs, next_obs, a
            log_prob_buf[t], value_buf[t], reward_buf[t] = float(log_prob), float(value), reward
            terminated_buf[t], truncated_buf[t] = float(terminated), float(truncated)
            episode_return += float(reward)
            episode_length += 1
            if terminated or truncated:
                finished_returns.append(episode_return)
                finished_lengths.append(episode_length)
                episode_return, episode_length = 0.0, 0
                obs, _ = env.reset()
            else:
                obs = next_obs
        global_step += horizon
        rollout = learner.Rollout(obs_buf, action_buf, log_prob_buf, value_buf, reward_buf,
                                  next_obs_buf, terminated_buf, truncated_buf)
        state, metrics = learner.update(state, rollout, update_key)
        row = {
            "global_step": float(global_step),
            "episodes": float(len(finished_returns)),
            "episode_return": float(np.mean(finished_returns)) if finished_returns else math.nan,
            "episode_length": float(np.mean(finished_lengths)) if finished_lengths else math.nan,
        }
        row.update({k: float(v) for k, v in metrics.items()})
        history.append(row)
    return state, history


def tasks_done(paths: run_dir.RunPaths) -> frozenset[int]:
    """The tasks of a rollout learner's run whose row is written (trained and evaluated)."""
    return frozenset(int(r["task_index"]) for r in run_dir.read_rows(paths.metrics))


def run_rollout(config, paths: run_dir.RunPaths, labels: list[str], progress: bool) -> list[dict]:
    """Train every task not yet done alone, one metrics row per task; returns every row."""
    learner = learner_of(config)
    module, hp = learner.load(), learner.hyper(config)
    done = tasks_done(paths)
    if progress:
        from otshare.train.progress import describe

        print(describe(config, paths.root, config.agent_steps if done else None), file=sys.stderr)
    for i, spec in enumerate(config.task_specs):
        if i in done:
            continue
        if progress:
            print(f"  task {i + 1} of {len(labels)}, {labels[i]}: training {config.agent_steps} "
                  f"steps ({learner.name}, alone)", file=sys.stderr)
        env = make_task_env(spec)
        t0 = time.perf_counter()
        state, history = train_task(module, env, hp, seed=env_seed(config.seed, i),
                                    total_steps=config.agent_steps)
        env.close()
        checkpoint.save_tree(paths.learner_state(i), state)
        ret, succ = evaluate_task(module.act, state, config, i)
        row = {
            "task": labels[i], "task_index": i, "agent_step": config.agent_steps,
            "total_step": config.agent_steps * len(labels), "eval_return": ret,
            "eval_success": succ, "share_weight": float("nan"),
            "train_return": history[-1]["episode_return"] if history else float("nan"),
            "wall_time_s": time.perf_counter() - t0,
        }
        run_dir.write_rows(paths.metrics, [row], "a")
        if progress:
            print(f"  {labels[i]}: eval return {ret:.3f}, success {succ:.2f}", file=sys.stderr)
    return run_dir.read_rows(paths.metrics)
