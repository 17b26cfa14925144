"""The batch every replay learner updates on: transitions drawn from the replay buffers
(:mod:`otshare.train.buffer`), built by the trainer (:func:`otshare.train.round.to_batch`)."""

from __future__ import annotations

from typing import NamedTuple

import jax

__all__ = ["Batch"]


class Batch(NamedTuple):
    """A batch of transitions (leading axis ``B``).

    Attributes
    ----------
    obs : array, shape (B, *obs_shape)
    action : int array, shape (B,)
    reward : float array, shape (B,)
    next_obs : array, shape (B, *obs_shape)
    terminated : float or bool array, shape (B,)
        1 where ``next_obs`` is terminal (no bootstrap). A time-limit truncation is *not* terminal.
    discount : float array, shape (B,), optional
        The factor of the bootstrapped value per sample, ``gamma ** m`` for an ``m``-step return
        (``reward`` then holds the discounted sum of the ``m`` rewards and ``next_obs`` the
        observation ``m`` steps on). None: ``config.gamma`` (one-step targets).
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    discount: jax.Array | None = None
