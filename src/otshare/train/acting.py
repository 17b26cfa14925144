"""Step 1 of a round: every agent acts in its environments and stores the transitions."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from otshare.sharing.labels import record_info
from otshare.train.buffer import Transitions, add
from otshare.train.novelty import count_bonus, new_counts
from otshare.train.tasks import agent_position, episode_success

if TYPE_CHECKING:
    from otshare.train.round import RoundContext

__all__ = ["act_and_store"]


def act_and_store(state, ctx: RoundContext) -> None:
    """Step 1 of a round: every env of every agent steps once (``state.streams`` per task; the
    agent acts on them in one batch); the transitions are stored in the task's buffer, their
    rewards with the learner's count bonus (``count_bonus``, :mod:`otshare.train.novelty`) if
    it has one; the episode returns are the env's rewards alone."""
    m, streams, relabel = len(state.envs), state.streams, ctx.relabel
    if state.agent_step < ctx.hp.learning_starts:
        actions = state.rng.integers(0, ctx.n_actions, size=m)
    else:
        obs = state.obs if streams == 1 else state.obs.reshape(
            (m // streams, streams) + state.obs.shape[1:])
        acts, state.key = ctx.steps.act_all(state.learners, obs, state.key, ctx.sampled)
        actions = np.asarray(acts).reshape(m)
    next_obs = np.empty_like(state.obs)  # stored: the true successor (terminal obs too)
    current = np.empty_like(state.obs)  # acted on next: the reset obs after an episode end
    reward = np.zeros(m, np.float32)
    terminated = np.zeros(m, np.float32)
    new_pos = np.empty_like(state.pos)
    info_rec = np.zeros((m, relabel.width if relabel is not None else 0), np.float32)
    ended = np.zeros(m, bool)
    for k, env in enumerate(state.envs):
        o, r, term, trunc, info = env.step(int(actions[k]))
        next_obs[k], current[k], reward[k], terminated[k] = o, o, r, float(term)
        ended[k] = term or trunc
        if relabel is not None:  # the step's own info, before a reset replaces it
            info_rec[k] = record_info(info, relabel)
        state.ep_return[k] += r
        if term or trunc:
            task = k // streams
            state.window.episode_returns[task].append(float(state.ep_return[k]))
            state.window.episode_successes[task].append(episode_success(env, term, float(r),
                                                                        info))
            state.ep_return[k] = 0.0
            current[k], info = env.reset()
        new_pos[k] = agent_position(info)
    stored = reward  # the env's reward, plus the exploration bonus if the learner has one
    if ctx.hp.count_bonus > 0:
        if state.visit_counts is None:
            state.visit_counts = new_counts(state.n_tasks)
        stored = reward + count_bonus(state.visit_counts, next_obs, streams, ctx.hp.count_bonus)
    state.buffers = add(
        state.buffers,
        Transitions(state.obs, actions.astype(np.int32), stored, next_obs, terminated,
                    state.pos, info_rec),
        ended, ctx.hp.n_step, ctx.hp.gamma, streams,
    )
    state.obs, state.pos = current, new_pos
    state.agent_step += streams
