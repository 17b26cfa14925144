"""A scripted task whose observations say where, when and after which action they were made.

Registered as ``OTShareTest/Scripted-v0`` (keyword ``marker``, the task's number). The
observation is ``(marker, episode, t, last action)`` as float32; episodes alternate: even episodes
(0, 2, ...) are cut by the time limit after ``trunc_len`` steps (truncated, not terminated), odd
ones terminate after ``term_len`` steps. The reward of a step says which step it was:
``0.01 * t + 0.1 * action (+ 1 on termination)``, ``t`` counted after the step.

It can relabel (``otshare.sharing.labels``): ``info`` holds ``t``, and the task's reward function
for any task's steps is :func:`relabelled` (reward ``10 * (marker + 1) + t``, terminal at t = 2),
so a relabelled batch says which task relabelled it.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

ID = "OTShareTest/Scripted-v0"
TRUNC_LEN, TERM_LEN = 5, 3


def reward(t: int, action: int, terminated: bool) -> float:
    return 0.01 * t + 0.1 * action + (1.0 if terminated else 0.0)


def n_step_row(episode: int, step: int, n_step: int, left: int, actions, gamma: float):
    """What an n-step buffer row must hold for the step taken at ``step`` of ``episode`` when
    ``left`` steps of its env (this one included) were stored after it and ``actions`` are the
    actions of those steps: ``(m, discounted reward, terminated)`` with ``m`` the rewards summed
    (cut at the episode's end and at the newest step)."""
    length = TERM_LEN if episode % 2 else TRUNC_LEN
    m = min(n_step, int(length - step), left)
    total = sum(gamma**j * reward(step + 1 + j, actions[j],
                                  episode % 2 == 1 and step + 1 + j == TERM_LEN)
                for j in range(m))
    return m, total, float(episode % 2 == 1 and step + m == TERM_LEN)


def relabelled(marker: int, t):
    """The reward function of task ``marker`` applied to steps ending at step ``t``."""
    t = np.asarray(t, np.float32)
    return 10.0 * (marker + 1) + t, (t == 2).astype(np.float32)


class ScriptedEnv(gym.Env):
    def __init__(self, marker: int = 0, trunc_len: int = TRUNC_LEN, term_len: int = TERM_LEN):
        self.marker, self.trunc_len, self.term_len = marker, trunc_len, term_len
        self.observation_space = gym.spaces.Box(-1e6, 1e6, (4,), np.float32)
        self.action_space = gym.spaces.Discrete(3)
        self.episode = -1

    relabel_keys = ("t",)

    def reward_for(self, info_next):
        return relabelled(self.marker, info_next["t"])

    def _obs(self) -> np.ndarray:
        return np.array([self.marker, self.episode, self.t, self.last], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 1
        self.t, self.last = 0, -1
        return self._obs(), {"t": self.t}

    def step(self, action):
        self.t += 1
        self.last = int(action)
        ends_by_termination = self.episode % 2 == 1
        terminated = ends_by_termination and self.t >= self.term_len
        truncated = not ends_by_termination and self.t >= self.trunc_len
        return (self._obs(), reward(self.t, self.last, terminated), terminated, truncated,
                {"t": self.t})


if ID not in gym.registry:
    gym.register(id=ID, entry_point=ScriptedEnv)


def tasks(n: int) -> tuple[str, ...]:
    """Task strings of ``n`` scripted tasks with markers 0..n-1."""
    return tuple(f"{ID}:marker={i}" for i in range(n))
