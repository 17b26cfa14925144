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


def _minigrid_like_images(n: int, seed: int = 0) -> np.ndarray:
    """Scaled images with the repeated cells of a MiniGrid view (walls, floor), so that the
    max-pool sees ties of equal patches, and random cells among them."""
    rng = np.random.default_rng(seed)
    cells = rng.random((4, 3)).astype(np.float32)
    return cells[rng.integers(0, 4, size=(n, 7, 7))]


def test_conv_encoder_equals_flax_conv_in_params_outputs_and_gradients():
    from otshare.agents.networks import ConvEncoder, FlaxConvEncoder

    x = jnp.asarray(_minigrid_like_images(32))
    ours, ref = ConvEncoder(), FlaxConvEncoder()
    params = ours.init(jax.random.key(3), x)
    ref_params = ref.init(jax.random.key(3), x)
    # the same tree, the same initial values: checkpoints of either load in the other
    assert jax.tree.structure(params) == jax.tree.structure(ref_params)
    for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(ref_params)):
        np.testing.assert_array_equal(a, b)
    # trained-looking params: nonzero biases, so that the ReLUs cut somewhere
    params = jax.tree.map(lambda p: p + 0.1 * jax.random.normal(jax.random.key(4), p.shape), params)
    np.testing.assert_allclose(ours.apply(params, x), ref.apply(params, x), atol=2e-6, rtol=1e-5)

    def loss(module):
        return lambda p: (module.apply(p, x) * jnp.arange(64.0)).sum()

    g_ours, g_ref = jax.grad(loss(ours))(params), jax.grad(loss(ref))(params)
    for a, b in zip(jax.tree.leaves(g_ours), jax.tree.leaves(g_ref)):
        # float32 rounding of sums over 32 images' positions: relative to the gradient's scale
        assert float(jnp.abs(a - b).max()) <= 1e-5 * float(jnp.abs(b).max()), a.shape


def test_patch_conv_matches_a_float64_convolution_by_hand():
    from otshare.agents.networks import PatchConv

    rng = np.random.default_rng(1)
    x = rng.standard_normal((2, 5, 4, 3)).astype(np.float32)
    conv = PatchConv(6, kernel_size=(3, 2))
    params = conv.init(jax.random.key(0), jnp.asarray(x))
    kernel = np.asarray(params["params"]["kernel"], np.float64)
    bias = rng.standard_normal(6)
    params = {"params": {"kernel": params["params"]["kernel"],
                         "bias": jnp.asarray(bias, jnp.float32)}}
    out = np.asarray(conv.apply(params, jnp.asarray(x)))
    expect = np.zeros((2, 3, 3, 6))
    for b in range(2):
        for r in range(3):
            for c in range(3):
                patch = x[b, r:r + 3, c:c + 2].astype(np.float64)
                expect[b, r, c] = np.einsum("ijk,ijko->o", patch, kernel) + bias
    np.testing.assert_allclose(out, expect, atol=1e-5)


def test_max_pool_2x2_drops_the_odd_row_and_column_as_valid_pooling_does():
    from otshare.agents.networks import max_pool_2x2

    x = jnp.arange(5 * 5, dtype=jnp.float32).reshape(1, 5, 5, 1)
    np.testing.assert_array_equal(max_pool_2x2(x)[0, :, :, 0], [[6, 8], [16, 18]])
