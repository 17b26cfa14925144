"""The batch every replay learner updates on: transitions drawn from the replay buffers
(:mod:`otshare.train.buffer`), built by the trainer (:func:`otshare.train.round.to_batch`)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from otshare.errors import UserError

__all__ = ["Batch", "check_batch"]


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


def check_batch(batch: Batch, weight: jax.Array, spec) -> jax.Array:
    """The per-sample weight (B,) of ``batch`` after checking every field's shape against the
    learner's ``spec`` (an ``EnvSpec``); ``ValueError`` naming the field."""
    b = batch.action.shape[0] if batch.action.ndim == 1 else -1
    expected = {
        "obs": (b,) + spec.obs_shape,
        "action": (b,),
        "reward": (b,),
        "next_obs": (b,) + spec.obs_shape,
        "terminated": (b,),
    }
    if batch.discount is not None:
        expected["discount"] = (b,)
    for name, shape in expected.items():
        got = tuple(getattr(batch, name).shape)
        if b < 0 or got != shape:
            raise UserError(f"batch.{name} must have shape {shape} (B={b}), got {got}")
    weight = jnp.asarray(weight, jnp.float32)
    if weight.shape not in ((), (b,)):
        raise UserError(f"weight must be a scalar or have shape ({b},), got {weight.shape}")
    return jnp.broadcast_to(weight, (b,))
