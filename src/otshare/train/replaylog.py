"""A training environment's own record of how it got where it is, so that a resumed run can bring
a fresh copy of it to the same state by replaying it, with no pickle.

:class:`ReplayLog` wraps every environment :func:`otshare.train.tasks.make_task_env` makes. It
changes nothing the env returns (observations, rewards, flags, infos, spaces, ``unwrapped``,
``spec``); it only records every reset (its seed, or None for an unseeded one), the random
state of the base env's ``np_random`` just before the current episode's reset when that reset
was not seeded, and every action since the env was made. The checkpoint
(:mod:`otshare.train.checkpoint`) stores that record and replays it on a fresh env.
"""

from __future__ import annotations

import array
from typing import Any

import gymnasium as gym

__all__ = ["ReplayLog", "replay_log"]


class ReplayLog(gym.Wrapper):
    """An env that records its resets and actions (module docstring).

    Attributes
    ----------
    actions : array.array of int64
        Every action since the env was made.
    resets : list of (int, int or None)
        Per reset, the number of actions taken before it and its seed (None: unseeded).
    episode_rng : dict or None
        ``env.unwrapped.np_random.bit_generator.state`` just before the current episode's reset
        if that reset was unseeded; None if it was seeded.
    replayable : bool
        False once a reset was given ``options`` or an action was not an integer: such a log
        cannot be replayed.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.actions = array.array("q")
        self.resets: list[tuple[int, int | None]] = []
        self.episode_rng: dict | None = None
        self.replayable = True

    @property
    def spec(self):
        """The wrapped env's spec, unchanged (this wrapper adds nothing to it)."""
        return self.env.spec

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options is not None:
            self.replayable = False
        self.episode_rng = (None if seed is not None
                            else self.env.unwrapped.np_random.bit_generator.state)
        self.resets.append((len(self.actions), None if seed is None else int(seed)))
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        try:
            self.actions.append(action)
        except (TypeError, OverflowError):  # not a Discrete action: nothing to replay
            self.replayable = False
        return self.env.step(action)


def replay_log(env: gym.Env) -> ReplayLog | None:
    """The :class:`ReplayLog` among ``env``'s wrappers (``env`` itself or one it wraps), or None."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, ReplayLog):
            return env
        env = env.env
    return None
