import dataclasses
import math

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from otshare.agents import ppo
from otshare.train.onpolicy import train_task
from otshare.agents.networks import spec_from_spaces

SPEC = spec_from_spaces(gym.spaces.Box(0, 255, (7, 7, 3), np.uint8), gym.spaces.Discrete(3))
SMALL = ppo.PPOConfig(num_steps=10, minibatch_size=4, update_epochs=2)


def make_rollout(seed: int = 0, t: int = 10) -> ppo.Rollout:
    rng = np.random.default_rng(seed)
    done = rng.random(t) < 0.2
    terminated = done & (rng.random(t) < 0.5)
    return ppo.Rollout(
        obs=rng.integers(0, 11, (t, 7, 7, 3)).astype(np.uint8),
        action=rng.integers(0, 3, t).astype(np.int32),
        log_prob=np.full(t, -math.log(3), np.float32),
        value=rng.normal(size=t).astype(np.float32),
        reward=rng.random(t).astype(np.float32),
        next_obs=rng.integers(0, 11, (t, 7, 7, 3)).astype(np.uint8),
        terminated=terminated.astype(np.float32),
        truncated=(done & ~terminated).astype(np.float32),
    )


def test_gae_by_hand():
    # t=2 ends by truncation (bootstrap V(final obs) = 3, cut the recursion), t=3 terminates
    adv, ret = ppo.compute_gae(
        reward=np.array([1.0, 0.0, 2.0, 1.0]),
        value=np.array([0.5, 1.0, 0.5, 2.0]),
        next_value=np.array([1.0, 0.5, 3.0, 4.0]),
        terminated=np.array([0.0, 0.0, 0.0, 1.0]),
        done=np.array([0.0, 0.0, 1.0, 1.0]),
        gamma=0.9,
        gae_lambda=0.5,
    )
    # deltas: 1.4, -0.55, 4.2, -1;  A3 = -1, A2 = 4.2, A1 = -0.55 + 0.45 * 4.2, A0 = 1.4 + 0.45 * A1
    np.testing.assert_allclose(adv, [2.003, 1.34, 4.2, -1.0], rtol=1e-6)
    np.testing.assert_allclose(ret, [2.503, 2.34, 4.7, 1.0], rtol=1e-6)


def test_rollout_gae_cuts_at_a_truncation_and_bootstraps_it():
    # the rollout of test_gae_by_hand: step 2 is cut by the time limit (truncated, not
    # terminated: V(final obs) = 3 bootstraps, but the recursion stops), step 3 terminates
    t = 4
    rollout = ppo.Rollout(
        obs=np.zeros((t, 7, 7, 3), np.uint8), action=np.zeros(t, np.int32),
        log_prob=np.zeros(t, np.float32), value=np.array([0.5, 1.0, 0.5, 2.0], np.float32),
        reward=np.array([1.0, 0.0, 2.0, 1.0], np.float32), next_obs=np.zeros((t, 7, 7, 3), np.uint8),
        terminated=np.array([0.0, 0.0, 0.0, 1.0], np.float32),
        truncated=np.array([0.0, 0.0, 1.0, 0.0], np.float32))
    adv, ret = ppo.rollout_gae(rollout, np.array([1.0, 0.5, 3.0, 4.0]), gamma=0.9,
                               gae_lambda=0.5)
    # deltas 1.4, -0.55, 4.2 (bootstrapped from V = 3), -1 (terminal: no bootstrap of V = 4);
    # A2 = delta2 alone (cut at the truncation), A1 = -0.55 + 0.45 A2, A0 = 1.4 + 0.45 A1
    np.testing.assert_allclose(adv, [2.003, 1.34, 4.2, -1.0], rtol=1e-6)
    np.testing.assert_allclose(ret, [2.503, 2.34, 4.7, 1.0], rtol=1e-6)


def test_gae_lambda_one_is_discounted_return_minus_value():
    rng = np.random.default_rng(0)
    r, v = rng.random(6), rng.random(6)
    next_v = np.append(v[1:], 0.7)
    adv, _ = ppo.compute_gae(r, v, next_v, np.zeros(6), np.zeros(6), gamma=0.9, gae_lambda=1.0)
    mc = [sum(0.9 ** (k - t) * r[k] for k in range(t, 6)) + 0.9 ** (6 - t) * 0.7 for t in range(6)]
    np.testing.assert_allclose(adv, np.array(mc) - v, rtol=1e-5)


def test_gae_shape_mismatch_raises():
    with pytest.raises(ValueError, match="1-D"):
        ppo.compute_gae(np.zeros(3), np.zeros(4), np.zeros(3), np.zeros(3), np.zeros(3), 0.9, 0.9)


def test_clipped_surrogate_by_hand():
    new = jnp.log(jnp.array([1.5, 0.5, 1.5, 0.5]))
    old = jnp.zeros(4)
    adv = jnp.array([1.0, 1.0, -1.0, -2.0])
    # per sample max(-A r, -A clip(r, 0.8, 1.2)): -1.2, -0.5, 1.5, 1.6
    np.testing.assert_allclose(ppo.clipped_surrogate_loss(new, old, adv, 0.2), 1.4 / 4, rtol=1e-6)
    np.testing.assert_allclose(
        ppo.clipped_surrogate_loss(new, old, adv, 0.2, mask=jnp.array([1.0, 1.0, 1.0, 0.0])),
        -0.2 / 3, rtol=1e-5)


def test_clipped_surrogate_gradient_vanishes_outside_the_clip():
    grad = jax.grad(lambda lp: ppo.clipped_surrogate_loss(lp, jnp.zeros(2), jnp.ones(2), 0.2))
    g = grad(jnp.log(jnp.array([1.5, 1.1])))
    assert g[0] == 0.0 and g[1] < 0.0


def test_value_loss_by_hand():
    np.testing.assert_allclose(ppo.value_loss(jnp.array([1.0, 3.0]), jnp.array([0.0, 1.0])), 1.25)


@pytest.mark.slow
def test_act_returns_consistent_log_prob_and_value():
    state = ppo.init(jax.random.key(0), SPEC, SMALL)
    obs = make_rollout().obs
    action, log_prob, value = ppo.act_with_value(state, obs, jax.random.key(1), False)
    assert action.shape == log_prob.shape == value.shape == (10,)
    logits = ppo._actor(SPEC, SMALL).apply(state.params["actor"], obs)
    expected = jax.nn.log_softmax(logits)[np.arange(10), action]
    np.testing.assert_allclose(log_prob, expected, rtol=1e-5)
    a0, _, v0 = ppo.act_with_value(state, obs[0], jax.random.key(1), True)
    assert a0.shape == () and int(a0) == int(jnp.argmax(logits[0]))
    np.testing.assert_allclose(v0, value[0], rtol=1e-5)


@pytest.mark.slow
def test_update_runs_deterministically_and_traces_once():
    traces = []

    def counted(*args):
        traces.append(1)
        return ppo.update_body(*args)

    update = jax.jit(counted)

    def run():
        state = ppo.init(jax.random.key(0), SPEC, SMALL)
        out = []
        for i in range(3):
            state, m = update(state, make_rollout(i), jax.random.key(i))
            out.append({k: float(v) for k, v in m.items()})
        return state, out

    state, first = run()
    _, second = run()
    assert first == second
    assert len(traces) == 1
    assert int(state.step) == 3
    assert all(math.isfinite(v) for row in first for v in row.values())


def test_minibatches_cover_the_rollout():
    assert ppo.PPOConfig().num_minibatches == 5  # ceil(600 / 128), the last one masked
    assert SMALL.num_minibatches == 3


def test_bad_rollout_shape_raises():
    state = ppo.init(jax.random.key(0), SPEC, SMALL)
    with pytest.raises(ValueError, match="rollout.value"):
        ppo.update(state, make_rollout()._replace(value=np.zeros(9, np.float32)), jax.random.key(0))


@pytest.mark.parametrize("field, value", [("clip_coef", 0.0), ("gae_lambda", 1.5),
                                          ("num_steps", 0), ("ent_coef", -1.0)])
def test_bad_config_raises(field, value):
    with pytest.raises(ValueError, match=field):
        ppo.PPOConfig(**{field: value})


def test_config_has_table_4_2_defaults():
    c = ppo.PPOConfig()
    assert (c.num_steps, c.update_epochs, c.minibatch_size, c.gamma, c.learning_rate, c.clip_coef,
            c.vf_coef, c.ent_coef, c.gae_lambda) == (600, 5, 128, 0.99, 1e-3, 0.2, 1.0, 0.01, 0.95)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.gamma = 0.9


@pytest.mark.slow
def test_train_ppo_from_id_is_deterministic():
    config = ppo.PPOConfig(num_steps=64, minibatch_size=32, update_epochs=1)
    state, h1 = train_task(ppo, "MiniGrid-Empty-5x5-v0", config, seed=3, total_steps=128)
    _, h2 = train_task(ppo, "MiniGrid-Empty-5x5-v0", config, seed=3, total_steps=128)
    assert state.spec.n_actions == 7 and state.spec.obs_shape == (7, 7, 3)  # ImgObsWrapper applied
    assert len(h1) == 2 and h1[-1]["global_step"] == 128
    np.testing.assert_equal(h1, h2)


def test_train_ppo_rejects_bad_budget():
    with pytest.raises(ValueError, match="total_steps"):
        train_task(ppo, "MiniGrid-Empty-5x5-v0", SMALL, seed=0, total_steps=0)


@pytest.mark.slow
def test_ppo_solves_empty_5x5():
    from _helpers import empty_5x5, greedy_return

    state, history = train_task(ppo, empty_5x5(), ppo.PPOConfig(), seed=0, total_steps=9000)
    assert history[-1]["episode_return"] > 0.9
    ret, success = greedy_return(
        empty_5x5(), lambda o: int(ppo.act(state, o, jax.random.key(0), True)), seed=100,
        episodes=5,
    )
    assert success == 1.0 and ret > 0.9
