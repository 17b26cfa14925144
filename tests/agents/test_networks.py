import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from otshare.agents.networks import (
    EnvSpec,
    init_network,
    make_network,
    preprocess,
    spec_from_env,
    spec_from_spaces,
)

IMAGE = gym.spaces.Box(0, 255, (7, 7, 3), np.uint8)


def test_minigrid_image_spec_scales_channels_to_unit_interval():
    spec = spec_from_spaces(IMAGE, gym.spaces.Discrete(3))
    assert spec == EnvSpec((7, 7, 3), 3, "image", (0.1, 0.2, 0.5))
    top = np.broadcast_to(np.array([10, 5, 2], np.uint8), (7, 7, 3))
    np.testing.assert_allclose(preprocess(top, spec), 1.0, rtol=1e-6)


def test_rgb_and_vector_specs():
    assert spec_from_spaces(IMAGE, gym.spaces.Discrete(4), "rgb").obs_scale == (1 / 255,)
    vec = spec_from_spaces(gym.spaces.Box(-1, 1, (5,), np.float32), gym.spaces.Discrete(2))
    assert (vec.obs_kind, vec.obs_shape, vec.obs_scale, vec.obs_dim) == ("vector", (5,), (1.0,), 5)


def test_spec_from_minigrid_env():
    from _helpers import empty_5x5

    assert spec_from_env(empty_5x5()).obs_shape == (7, 7, 3)


@pytest.mark.parametrize(
    "obs_space, act_space, match",
    [
        (gym.spaces.Dict({"image": IMAGE}), gym.spaces.Discrete(3), "ImgObsWrapper"),
        (IMAGE, gym.spaces.Box(-1, 1, (2,)), "Discrete"),
        (IMAGE, gym.spaces.Discrete(3, start=1), "start at 0"),
        (gym.spaces.Box(0, 1, (4, 4)), gym.spaces.Discrete(3), "rank 1"),
        (gym.spaces.Discrete(5), gym.spaces.Discrete(3), "Box"),
        (gym.spaces.Box(0, 255, (7, 7, 4), np.uint8), gym.spaces.Discrete(3), "3 channels"),
    ],
)
def test_unsupported_spaces_raise(obs_space, act_space, match):
    with pytest.raises(ValueError, match=match):
        spec_from_spaces(obs_space, act_space)


@pytest.mark.slow
@pytest.mark.parametrize("encoder", ["flat", "conv"])
def test_network_shapes(encoder):
    spec = spec_from_spaces(IMAGE, gym.spaces.Discrete(3))
    net = make_network(spec, 3, (64, 64), encoder)
    params = init_network(net, jax.random.key(0))
    out = net.apply(params, jnp.zeros((5, 7, 7, 3), jnp.uint8))
    assert out.shape == (5, 3)


def test_flat_network_is_147_64_64_out():
    spec = spec_from_spaces(IMAGE, gym.spaces.Discrete(3))
    params = init_network(make_network(spec, 3), jax.random.key(0))
    shapes = [x.shape for x in jax.tree.leaves(params) if x.ndim == 2]
    assert shapes == [(147, 64), (64, 64), (64, 3)]


def test_unknown_encoder_raises():
    spec = spec_from_spaces(IMAGE, gym.spaces.Discrete(3))
    with pytest.raises(ValueError, match="encoder"):
        make_network(spec, 3, encoder="resnet")
