"""Evaluation: a learner's mean return and success per task, on fresh evaluation environments.

Evaluation envs are separate from the training envs and seeded from the run seed, so the same
learners always get the same score: episode ``e`` of task ``i`` resets with
:func:`otshare.seeds.eval_seed` ``(seed, i, e)`` and the actions are drawn with the key
:func:`otshare.seeds.eval_key_seed` ``(seed)``. Success is
:func:`otshare.train.tasks.episode_success` (NaN for tasks without a notion of success).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from otshare.seeds import eval_key_seed, eval_seed
from otshare.train.tasks import episode_success, make_task_env

__all__ = ["evaluate", "evaluate_task", "play_episode"]


def evaluate(learners, config, episodes: int | None = None, key: jax.Array | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Mean return and success rate per task of a replay learner's stacked states (leading task
    axis), all tasks stepped together, over ``episodes`` episodes (default
    ``config.eval_episodes``)."""
    from otshare.agents.registry import learner_of
    from otshare.train.steps import replay_steps

    act_all = replay_steps(learner_of(config).load()).act_all
    specs = config.task_specs
    episodes = config.eval_episodes if episodes is None else episodes
    envs = [make_task_env(s) for s in specs]
    n = len(envs)
    key = jax.random.PRNGKey(eval_key_seed(config.seed)) if key is None else key
    greedy = jnp.asarray(config.eval_greedy)
    returns = np.zeros((n, episodes))
    success = np.zeros((n, episodes))
    for e in range(episodes):
        obs = np.stack([env.reset(seed=eval_seed(config.seed, i, e))[0]
                        for i, env in enumerate(envs)])
        done = np.zeros(n, bool)
        while not done.all():
            actions, key = act_all(learners, obs, key, greedy)
            actions = np.asarray(actions)
            for i, env in enumerate(envs):
                if done[i]:
                    continue
                o, r, term, trunc, info = env.step(int(actions[i]))
                returns[i, e] += float(r)
                obs[i] = o
                if term or trunc:
                    done[i] = True
                    success[i, e] = episode_success(env, term, float(r), info)
    for env in envs:
        env.close()
    return returns.mean(1), success.mean(1)


def play_episode(env, policy: Callable, seed: int, frames: list | None = None
                 ) -> tuple[float, float]:
    """One episode of ``policy(obs) -> action`` on ``env`` reset with ``seed``: its return and
    success (:func:`otshare.train.tasks.episode_success`); with ``frames``, ``env.render()`` of
    every state is appended to it (the env must render ``rgb_array``)."""
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    if frames is not None:
        frames.append(env.render())
    while not done:
        obs, r, term, trunc, info = env.step(int(policy(obs)))
        total += float(r)
        done = term or trunc
        if frames is not None:
            frames.append(env.render())
    return total, episode_success(env, term, float(r), info)


def evaluate_task(act: Callable, state, config, task: int,
                  episodes: int | None = None) -> tuple[float, float]:
    """Mean return and success rate of one task's learner ``state`` (a rollout learner, trained
    alone), ``act(state, obs, key, greedy) -> action``, over ``episodes`` episodes."""
    env = make_task_env(config.task_specs[task])
    episodes = config.eval_episodes if episodes is None else episodes
    key = [jax.random.PRNGKey(eval_key_seed(config.seed))]

    def policy(obs):  # a fresh subkey per action, one stream over every episode
        key[0], sub = jax.random.split(key[0])
        return act(state, jnp.asarray(obs), sub, config.eval_greedy)

    scores = [play_episode(env, policy, eval_seed(config.seed, task, e)) for e in range(episodes)]
    env.close()
    returns, successes = zip(*scores)
    return float(np.mean(returns)), float(np.mean(successes))
