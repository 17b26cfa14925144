"""Observation/action specs and the small networks shared by the learners.

The default observation of our tasks is MiniGrid's egocentric ``7 x 7 x 3`` uint8 image, whose
channels are *categorical indices*, not intensities: object type (0..10), colour (0..5) and door
state (0..2) (``minigrid.core.constants``). The default network flattens that image, scales each
channel by its largest index so every input lies in ``[0, 1]``, and feeds the 147 numbers to an MLP
with two hidden layers of 64 units. A small convolutional encoder (the one of
``rl-starter-files``: conv 16-32-64 with 2x2 kernels) is available as ``encoder="conv"``; see
``docs/agents.md`` for the measurement that made the MLP the default.

Every network is a ``flax.linen`` module whose parameters are a plain pytree; the modules themselves
are rebuilt from a hashable :class:`EnvSpec` and the learner's config, so they never live in state.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Literal

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "MINIGRID_CHANNEL_MAX",
    "EnvSpec",
    "spec_from_spaces",
    "spec_from_env",
    "preprocess",
    "split_batch",
    "MLP",
    "ConvEncoder",
    "FlaxConvEncoder",
    "PatchConv",
    "max_pool_2x2",
    "ObsNetwork",
    "make_network",
    "init_network",
]

#: Largest index of each channel of MiniGrid's symbolic image: object type, colour, state.
MINIGRID_CHANNEL_MAX: tuple[float, float, float] = (10.0, 5.0, 2.0)

from otshare.agents.config import Encoder  # noqa: E402 - re-exported
from otshare.errors import UserError


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    """What a learner needs to know about a task's spaces (hashable, so it can be static in jit).

    Attributes
    ----------
    obs_shape : tuple of int
        Shape of one observation, e.g. ``(7, 7, 3)`` or ``(n,)``.
    n_actions : int
        Number of discrete actions ``|A|``.
    obs_kind : {"image", "vector"}
        ``"image"`` for a rank-3 ``(H, W, C)`` observation, ``"vector"`` for a rank-1 one.
    obs_scale : tuple of float
        Multiplier applied to the observation after the cast to float32, broadcast along its last
        axis (one value per channel, or a single value for all).
    """

    obs_shape: tuple[int, ...]
    n_actions: int
    obs_kind: Literal["image", "vector"]
    obs_scale: tuple[float, ...] = (1.0,)

    @property
    def obs_dim(self) -> int:
        """Number of scalars in one observation."""
        return int(math.prod(self.obs_shape))


def spec_from_spaces(
    observation_space,
    action_space,
    image_encoding: Literal["minigrid", "rgb"] = "minigrid",
) -> EnvSpec:
    """Build an :class:`EnvSpec` from gymnasium spaces.

    Parameters
    ----------
    observation_space : gymnasium.spaces.Box
        A rank-3 ``(H, W, C)`` image or a rank-1 vector. Dict observations (stock MiniGrid) must be
        reduced first, e.g. with ``minigrid.wrappers.ImgObsWrapper``.
    action_space : gymnasium.spaces.Discrete
        Discrete actions starting at 0.
    image_encoding : {"minigrid", "rgb"}
        How to scale a uint8 image: ``"minigrid"`` divides each of the 3 channels by its largest
        symbolic index :data:`MINIGRID_CHANNEL_MAX`; ``"rgb"`` divides by 255. Float images and
        vectors are not scaled.

    Returns
    -------
    EnvSpec

    Raises
    ------
    ValueError
        If a space is of an unsupported type or shape.

    Examples
    --------
    >>> import gymnasium as gym, numpy as np
    >>> obs = gym.spaces.Box(0, 255, (7, 7, 3), np.uint8)
    >>> spec_from_spaces(obs, gym.spaces.Discrete(3)).obs_scale
    (0.1, 0.2, 0.5)
    """
    from gymnasium import spaces

    if not isinstance(action_space, spaces.Discrete):
        raise UserError(
            f"action_space must be gymnasium.spaces.Discrete, got {action_space!r}; "
            "the learners here are discrete-action SAC and PPO"
        )
    if int(action_space.start) != 0:
        raise UserError(f"action_space must start at 0, got start={action_space.start}")
    if isinstance(observation_space, spaces.Dict):
        raise UserError(
            f"observation_space is a Dict with keys {list(observation_space.spaces)}; wrap the env "
            "to a single Box first, e.g. minigrid.wrappers.ImgObsWrapper for MiniGrid"
        )
    if not isinstance(observation_space, spaces.Box):
        raise UserError(
            f"observation_space must be gymnasium.spaces.Box, got {observation_space!r}"
        )
    shape = tuple(int(s) for s in observation_space.shape)
    n_actions = int(action_space.n)
    if len(shape) == 1:
        return EnvSpec(obs_shape=shape, n_actions=n_actions, obs_kind="vector")
    if len(shape) != 3:
        raise UserError(
            f"observation_space must have rank 1 (vector) or 3 (H, W, C image), got shape {shape}"
        )
    if observation_space.dtype != np.uint8:
        return EnvSpec(obs_shape=shape, n_actions=n_actions, obs_kind="image")
    if image_encoding == "minigrid":
        if shape[-1] != 3:
            raise UserError(
                f"image_encoding='minigrid' needs 3 channels (type, colour, state), "
                f"got shape {shape}"
            )
        scale = tuple(1.0 / m for m in MINIGRID_CHANNEL_MAX)
    elif image_encoding == "rgb":
        scale = (1.0 / 255.0,)
    else:
        raise UserError(f"image_encoding must be 'minigrid' or 'rgb', got {image_encoding!r}")
    return EnvSpec(obs_shape=shape, n_actions=n_actions, obs_kind="image", obs_scale=scale)


def spec_from_env(env, image_encoding: Literal["minigrid", "rgb"] = "minigrid") -> EnvSpec:
    """:func:`spec_from_spaces` on ``env.observation_space`` and ``env.action_space``."""
    return spec_from_spaces(env.observation_space, env.action_space, image_encoding)


def split_batch(obs: jax.Array, spec: EnvSpec) -> tuple[jax.Array, bool]:
    """Return ``(batch, single)``: ``obs`` as a batch ``(N, *obs_shape)``, and whether it was one
    observation. Raises ``ValueError`` for any other shape."""
    if tuple(obs.shape) == spec.obs_shape:
        return obs[None], True
    if obs.ndim == len(spec.obs_shape) + 1 and tuple(obs.shape[1:]) == spec.obs_shape:
        return obs, False
    raise UserError(
        f"obs must have shape {spec.obs_shape} or (N, *{spec.obs_shape}), got {obs.shape}"
    )


def preprocess(obs: jax.Array, spec: EnvSpec) -> jax.Array:
    """Cast a batch of observations to float32 and scale it channel-wise.

    Parameters
    ----------
    obs : array, shape (..., *spec.obs_shape)
    spec : EnvSpec

    Returns
    -------
    array of float32, same shape as ``obs``.
    """
    return jnp.asarray(obs, jnp.float32) * jnp.asarray(spec.obs_scale, jnp.float32)


class MLP(nn.Module):
    """Dense layers with an activation between them and a linear output.

    Weights use orthogonal initialisation (gain ``hidden_gain`` for hidden layers and
    ``out_gain`` for the output layer) and zero biases, as in CleanRL's PPO.
    """

    hidden_sizes: Sequence[int]
    out_dim: int
    activation: str = "relu"
    hidden_gain: float = math.sqrt(2.0)
    out_gain: float = 1.0

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = getattr(nn, self.activation)
        for width in self.hidden_sizes:
            x = nn.Dense(width, kernel_init=nn.initializers.orthogonal(self.hidden_gain))(x)
            x = act(x)
        return nn.Dense(self.out_dim, kernel_init=nn.initializers.orthogonal(self.out_gain))(x)


class PatchConv(nn.Module):
    """A stride-1 ``VALID`` convolution computed as one matrix product: the ``kh * kw`` shifted
    views of the input are concatenated on the channel axis (im2col) and multiplied by the kernel
    reshaped to ``(kh * kw * c_in, c_out)``.

    Its parameters are ``nn.Conv``'s (``kernel`` of shape ``(kh, kw, c_in, c_out)`` with
    ``lecun_normal`` init, ``bias`` zeros), so under the same module name it initialises to the
    same values and reads the same checkpoints; its output equals ``nn.Conv``'s up to float32
    rounding (tests/agents/test_networks.py). Why not ``nn.Conv``: on XLA's CPU backend the
    convolution of a 7x7 image with a 2x2 kernel is slower than the same FLOPs as a product
    (benchmarks/dqn_update.py, docs/agents.md).
    """

    features: int
    kernel_size: tuple[int, int] = (2, 2)

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        kh, kw = self.kernel_size
        c_in = x.shape[-1]
        kernel = self.param("kernel", nn.initializers.lecun_normal(),
                            (kh, kw, c_in, self.features))
        bias = self.param("bias", nn.initializers.zeros_init(), (self.features,))
        h, w = x.shape[-3] - kh + 1, x.shape[-2] - kw + 1
        # (i, j, c) order on the channel axis, the kernel's row-major order
        patches = jnp.concatenate(
            [x[..., i:i + h, j:j + w, :] for i in range(kh) for j in range(kw)], axis=-1)
        return patches @ kernel.reshape(kh * kw * c_in, self.features) + bias


def max_pool_2x2(x: jax.Array) -> jax.Array:
    """``nn.max_pool(x, (2, 2), strides=(2, 2))`` (``VALID``) as a reshape and a max, which XLA's
    CPU backend differentiates faster than a reduce-window.

    The outputs are equal. The gradients differ only at ties: a window with several equal maxima
    passes its gradient to all of them in equal parts, where ``nn.max_pool`` gives it all to the
    first. The parameter gradients are still the same where the tied values come from equal input
    patches (the walls and floor of a MiniGrid view; tested), and nothing differentiates the
    observations themselves."""
    h, w = x.shape[-3] // 2, x.shape[-2] // 2
    x = x[..., :2 * h, :2 * w, :]
    return x.reshape(x.shape[:-3] + (h, 2, w, 2, x.shape[-1])).max(axis=(-4, -2))


class ConvEncoder(nn.Module):
    """The small MiniGrid encoder of ``rl-starter-files``: conv16 2x2, maxpool 2x2, conv32 2x2,
    conv64 2x2 (ReLU), flattened. A 7x7 input gives 64 features. The convolutions are
    :class:`PatchConv` under ``nn.Conv``'s names (``Conv_0`` .. ``Conv_2``)."""

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = nn.relu(PatchConv(16, name="Conv_0")(x))
        x = max_pool_2x2(x)
        x = nn.relu(PatchConv(32, name="Conv_1")(x))
        x = nn.relu(PatchConv(64, name="Conv_2")(x))
        return x.reshape(x.shape[:-3] + (-1,))


class FlaxConvEncoder(nn.Module):
    """:class:`ConvEncoder` with flax's own ``nn.Conv`` and ``nn.max_pool``: the reference that
    ``ConvEncoder`` is tested (tests/agents/test_networks.py) and benchmarked
    (benchmarks/dqn_update.py) against. Same parameter tree."""

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = nn.relu(nn.Conv(16, (2, 2), padding="VALID")(x))
        x = nn.max_pool(x, (2, 2), strides=(2, 2))
        x = nn.relu(nn.Conv(32, (2, 2), padding="VALID")(x))
        x = nn.relu(nn.Conv(64, (2, 2), padding="VALID")(x))
        return x.reshape(x.shape[:-3] + (-1,))


class ObsNetwork(nn.Module):
    """Observation batch ``(B, *obs_shape)`` -> ``(B, out_dim)``: preprocess, encode, MLP head."""

    spec: EnvSpec
    out_dim: int
    hidden_sizes: Sequence[int] = (64, 64)
    encoder: Encoder = "flat"
    activation: str = "relu"
    out_gain: float = 1.0

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        n_obs_axes = len(self.spec.obs_shape)
        x = preprocess(obs, self.spec)
        if self.encoder == "conv" and self.spec.obs_kind == "image":
            x = ConvEncoder()(x)
        else:
            x = x.reshape(x.shape[: x.ndim - n_obs_axes] + (-1,))
        return MLP(self.hidden_sizes, self.out_dim, self.activation, out_gain=self.out_gain)(x)


def make_network(
    spec: EnvSpec,
    out_dim: int,
    hidden_sizes: Sequence[int] = (64, 64),
    encoder: Encoder = "flat",
    activation: str = "relu",
    out_gain: float = 1.0,
) -> ObsNetwork:
    """Build the module; ``encoder="conv"`` applies to image specs (vectors stay flat)."""
    if encoder not in ("flat", "conv"):
        raise UserError(f"encoder must be 'flat' or 'conv', got {encoder!r}")
    return ObsNetwork(spec, out_dim, tuple(hidden_sizes), encoder, activation, out_gain)


def init_network(module: ObsNetwork, key: jax.Array) -> dict:
    """Initialise ``module``'s parameters on a dummy batch of one observation."""
    dummy = jnp.zeros((1,) + module.spec.obs_shape, jnp.float32)
    return module.init(key, dummy)
