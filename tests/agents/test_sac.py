import dataclasses
import math

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from otshare.agents import sac
from otshare.agents.networks import spec_from_spaces

SPEC = spec_from_spaces(gym.spaces.Box(0, 255, (7, 7, 3), np.uint8), gym.spaces.Discrete(3))
B = 8


def make_batch(seed: int = 0, b: int = B) -> sac.Batch:
    rng = np.random.default_rng(seed)
    obs = rng.integers(0, 11, (b, 7, 7, 3)).astype(np.uint8)
    next_obs = rng.integers(0, 11, (b, 7, 7, 3)).astype(np.uint8)
    return sac.Batch(
        obs=obs,
        action=rng.integers(0, 3, b).astype(np.int32),
        reward=rng.random(b).astype(np.float32),
        next_obs=next_obs,
        terminated=(rng.random(b) < 0.3).astype(np.float32),
    )


def leaves_equal(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


# ----------------------------------------------------------------------------- hand-made values
def test_soft_target_by_hand():
    # 2 samples, 3 actions, uniform policy:
    # sum_a pi (min Q - alpha log pi) = mean_a(min Q) + alpha log 3
    probs = jnp.full((2, 3), 1 / 3)
    log_probs = jnp.log(probs)
    q1t = jnp.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    q2t = jnp.array([[2.0, 1.0, 4.0], [-3.0, 0.0, 3.0]])  # min: [1, 1, 3] and [-3, 0, 0]
    y = sac.soft_target(probs, log_probs, q1t, q2t, jnp.array([0.5, 1.0]), jnp.array([0.0, 1.0]),
                        alpha=0.5, gamma=0.9)
    expected0 = 0.5 + 0.9 * (5 / 3 + 0.5 * math.log(3))
    expected1 = 1.0  # terminated: reward only
    np.testing.assert_allclose(y, [expected0, expected1], rtol=1e-6)


def test_critic_loss_by_hand():
    q1 = jnp.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    q2 = q1 + 1.0
    action = jnp.array([2, 0])
    target = jnp.array([1.0, 2.0])
    weight = jnp.array([1.0, 0.5])
    qf1_loss, qf2_loss = sac.critic_loss(q1, q2, action, target, weight)
    # q1(s,a) = [3, 4]: errors [2, 2]; q2: errors [3, 3]
    np.testing.assert_allclose(qf1_loss, (1.0 * 4 + 0.5 * 4) / 2)
    np.testing.assert_allclose(qf2_loss, (1.0 * 9 + 0.5 * 9) / 2)


def test_actor_and_alpha_loss_by_hand():
    probs = jnp.array([[0.5, 0.25, 0.25], [1.0, 0.0, 0.0]])
    log_probs = jnp.log(jnp.maximum(probs, 1e-30))
    q1 = jnp.array([[1.0, 0.0, 2.0], [3.0, 1.0, 1.0]])
    q2 = jnp.array([[0.0, 1.0, 2.0], [4.0, 0.0, 0.0]])  # min: [0, 0, 2], [3, 0, 0]
    weight = jnp.array([2.0, 1.0])
    alpha = 0.1
    h0 = -(0.5 * math.log(0.5) + 2 * 0.25 * math.log(0.25))  # entropy of sample 0, 1.0397 nats
    per0 = -alpha * h0 - (0.25 * 2.0)
    per1 = -3.0
    np.testing.assert_allclose(sac.actor_loss(probs, log_probs, q1, q2, alpha, weight),
                               (2.0 * per0 + 1.0 * per1) / 2, rtol=1e-6)
    # actor_q="mean": the average of the critics, [0.5, 0.5, 2], [3.5, 0.5, 0.5]
    mean0 = -alpha * h0 - (0.5 * 0.5 + 0.25 * 0.5 + 0.25 * 2.0)
    mean1 = -3.5
    np.testing.assert_allclose(sac.actor_loss(probs, log_probs, q1, q2, alpha, weight, "mean"),
                               (2.0 * mean0 + 1.0 * mean1) / 2, rtol=1e-6)
    # alpha loss = mean_i w_i alpha (H_i - target)
    tgt = 0.4 * math.log(3)
    expected = (2.0 * alpha * (h0 - tgt) + 1.0 * alpha * (0.0 - tgt)) / 2
    np.testing.assert_allclose(sac.alpha_loss(jnp.log(alpha), probs, log_probs, tgt, weight),
                               expected, rtol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("entropy_backup", [True, False])
def test_update_metrics_match_float64_numpy_recomputation(entropy_backup):
    # entropy_backup=False: the critics' target drops -alpha log pi(s') (SACLite); the actor's
    # and the temperature's losses keep alpha
    config = sac.SACConfig(alpha=0.3, entropy_backup=entropy_backup)
    state = sac.init(jax.random.key(0), SPEC, config)
    # move the online critics away from the targets so the test sees which is used where
    state = state.replace(qf1_params=jax.tree.map(lambda x: x * 1.5, state.qf1_params))
    batch = make_batch(1)
    weight = np.linspace(0.0, 2.0, B).astype(np.float32)
    _, m = sac.update(state, batch, weight, jax.random.key(1))

    f64 = lambda x: np.asarray(x, np.float64)  # noqa: E731
    probs_next, logp_next = map(f64, sac.policy(state, batch.next_obs))
    target_state = state.replace(qf1_params=state.qf1_target_params,
                                 qf2_params=state.qf2_target_params)
    q1t, q2t = map(f64, sac.q_values(target_state, batch.next_obs))
    alpha = 0.3
    backup = alpha if entropy_backup else 0.0
    v_next = np.sum(probs_next * (np.minimum(q1t, q2t) - backup * logp_next), axis=1)
    y = batch.reward + 0.99 * (1 - batch.terminated) * v_next
    q1, q2 = map(f64, sac.q_values(state, batch.obs))
    rows = np.arange(B)
    qf1_loss = np.mean(weight * (q1[rows, batch.action] - y) ** 2)
    qf2_loss = np.mean(weight * (q2[rows, batch.action] - y) ** 2)
    probs, logp = map(f64, sac.policy(state, batch.obs))
    entropy = -np.sum(probs * logp, axis=1)
    alpha_loss = np.mean(weight * alpha * (entropy - 0.4 * math.log(3)))
    np.testing.assert_allclose(m["qf1_loss"], qf1_loss, rtol=1e-4)
    np.testing.assert_allclose(m["qf2_loss"], qf2_loss, rtol=1e-4)
    np.testing.assert_allclose(m["alpha_loss"], alpha_loss, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(m["entropy"], entropy.mean(), rtol=1e-5)
    np.testing.assert_allclose(m["alpha"], alpha, rtol=1e-6)


def _adam_step64(params, grads, adam_state, lr, eps, b1=0.9, b2=0.999):
    """One Adam step in float64 from optax's ScaleByAdamState (mu, nu, count)."""
    count = int(adam_state.count) + 1

    def leaf(p, g, mu, nu):
        m = b1 * np.asarray(mu, np.float64) + (1 - b1) * g
        v = b2 * np.asarray(nu, np.float64) + (1 - b2) * g**2
        m_hat, v_hat = m / (1 - b1**count), v / (1 - b2**count)
        return np.asarray(p, np.float64) - lr * m_hat / (np.sqrt(v_hat) + eps)

    return jax.tree.map(leaf, params, grads, adam_state.mu, adam_state.nu)


@pytest.mark.slow
@pytest.mark.parametrize("actor_q", ["min", "mean"])
def test_actor_step_matches_float64_recomputation_against_the_updated_critics(actor_q):
    config = sac.SACConfig(alpha=0.3, actor_q=actor_q)
    state = sac.init(jax.random.key(0), SPEC, config)
    # a first update, so that Adam's moments are not fresh (a first Adam step is ~lr * sign(g),
    # which would hide most of the gradient)
    state, _ = sac.update(state, make_batch(2), np.ones(B, np.float32), jax.random.key(1))
    batch = make_batch(3)
    weight = np.linspace(0.2, 1.8, B).astype(np.float32)
    new, m = sac.update(state, batch, weight, jax.random.key(2))
    alpha = float(np.exp(np.float64(state.log_alpha)))  # the temperature before this step

    def expected(critics):
        q1, q2 = (np.asarray(q, np.float64) for q in sac.q_values(critics, batch.obs))
        min_q = np.minimum(q1, q2) if actor_q == "min" else (q1 + q2) / 2
        with jax.enable_x64(True):
            def loss(actor_params):
                probs, logp = sac.policy(state.replace(actor_params=actor_params), batch.obs)
                per_sample = jnp.sum(probs * (alpha * logp - min_q), axis=-1)
                return jnp.mean(jnp.asarray(weight, jnp.float64) * per_sample)

            p64 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), state.actor_params)
            value, grads = jax.value_and_grad(loss)(p64)
            grads = jax.tree.map(np.asarray, grads)
        params = _adam_step64(state.actor_params, grads, state.actor_opt_state[0],
                              config.policy_lr, config.adam_eps)
        return float(value), params

    loss_new, params_new = expected(new)  # the actor is trained against the updated critics
    loss_old, params_old = expected(state)
    np.testing.assert_allclose(m["actor_loss"], loss_new, rtol=1e-5)
    for got, want, stale in zip(jax.tree.leaves(new.actor_params), jax.tree.leaves(params_new),
                                jax.tree.leaves(params_old)):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)
    # the check can tell the two critics apart
    assert abs(loss_new - loss_old) > 1e-3 * abs(loss_new)
    assert any(not np.allclose(a, b, rtol=1e-5, atol=1e-7)
               for a, b in zip(jax.tree.leaves(params_new), jax.tree.leaves(params_old)))


# ----------------------------------------------------------------------------- weights
@pytest.mark.slow
def test_zero_weight_gives_zero_gradients():
    rng = np.random.default_rng(0)
    q1, q2 = (jnp.asarray(rng.normal(size=(2, 3)), jnp.float32) for _ in range(2))
    logits = jnp.asarray(rng.normal(size=(2, 3)), jnp.float32)
    zero = jnp.zeros(2)

    def pi_loss(logits):
        return sac.actor_loss(jax.nn.softmax(logits), jax.nn.log_softmax(logits), q1, q2, 0.2, zero)

    def q_loss(q1, q2):
        return sum(sac.critic_loss(q1, q2, jnp.array([0, 2]), jnp.array([1.0, -1.0]), zero))

    def a_loss(log_alpha):
        probs, log_probs = jax.nn.softmax(logits), jax.nn.log_softmax(logits)
        return sac.alpha_loss(log_alpha, probs, log_probs, 0.4, zero)

    assert not np.any(jax.grad(pi_loss)(logits))
    assert not np.any(np.concatenate([np.ravel(g) for g in jax.grad(q_loss, (0, 1))(q1, q2)]))
    assert jax.grad(a_loss)(jnp.float32(0.0)) == 0.0


@pytest.mark.parametrize("warm", [False, True])
def test_zero_weight_update_leaves_state_unchanged(warm):
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig())
    if warm:  # Adam has momentum now: a naive zero-gradient step would still move the params
        for i in range(3):
            state, _ = sac.update(state, make_batch(i), jnp.ones(B), jax.random.key(i))
    new_state, _ = sac.update(state, make_batch(9), jnp.zeros(B), jax.random.key(9))
    assert leaves_equal(new_state, state)


def test_loss_terms_and_gradients_are_linear_in_weight():
    rng = np.random.default_rng(0)
    q1, q2 = (jnp.asarray(rng.normal(size=(4, 3)), jnp.float32) for _ in range(2))
    action, target = jnp.array([0, 1, 2, 1]), jnp.asarray(rng.normal(size=4), jnp.float32)
    w = jnp.asarray(rng.random(4), jnp.float32)

    def q_loss(q1, w):
        return sum(sac.critic_loss(q1, q2, action, target, w))

    np.testing.assert_allclose(q_loss(q1, 3.0 * w), 3.0 * q_loss(q1, w), rtol=1e-6)
    np.testing.assert_allclose(jax.grad(q_loss)(q1, 3.0 * w), 3.0 * jax.grad(q_loss)(q1, w),
                               rtol=1e-6)


def test_zero_weighted_samples_do_not_contribute():
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig())
    batch, other = make_batch(0), make_batch(1)
    half = np.arange(B) < B // 2
    mixed = sac.Batch(*(None if x is None else
                        np.where(half.reshape((B,) + (1,) * (np.ndim(x) - 1)), x, y)
                        for x, y in zip(batch, other)))
    weight = jnp.asarray(half, jnp.float32)
    s1, m1 = sac.update(state, batch, weight, jax.random.key(0))
    s2, m2 = sac.update(state, mixed, weight, jax.random.key(0))
    # the zero-weighted half differs only in data: same losses, same new state
    for name in ("qf1_loss", "qf2_loss", "actor_loss", "alpha_loss"):
        np.testing.assert_allclose(m1[name], m2[name], rtol=1e-6)
    for a, b in zip(jax.tree.leaves(s1), jax.tree.leaves(s2)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)


@pytest.mark.slow
def test_scalar_weight_broadcasts():
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig())
    batch = make_batch(0)
    _, m_scalar = sac.update(state, batch, 0.5, jax.random.key(0))
    _, m_vector = sac.update(state, batch, jnp.full(B, 0.5), jax.random.key(0))
    assert {k: float(v) for k, v in m_scalar.items()} == {k: float(v) for k, v in m_vector.items()}


# ----------------------------------------------------------------------------- mechanics
def test_polyak_target_update():
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig())
    new, _ = sac.update(state, make_batch(0), jnp.ones(B), jax.random.key(0))
    for online, old, tgt in zip(jax.tree.leaves(new.qf1_params),
                                jax.tree.leaves(state.qf1_target_params),
                                jax.tree.leaves(new.qf1_target_params)):
        np.testing.assert_allclose(tgt, 0.95 * old + 0.05 * online, rtol=1e-5, atol=1e-7)
    assert int(new.step) == 1


@pytest.mark.slow
def test_fixed_alpha_when_not_autotuned():
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig(autotune=False, alpha=0.2))
    for i in range(3):
        state, m = sac.update(state, make_batch(i), jnp.ones(B), jax.random.key(i))
    np.testing.assert_allclose(jnp.exp(state.log_alpha), 0.2, rtol=1e-6)


def test_target_entropy_reading():
    assert sac.target_entropy(sac.SACConfig(), 3) == pytest.approx(0.4 * math.log(3))
    assert sac.target_entropy(sac.SACConfig(target_entropy_nats=0.4), 7) == 0.4


def test_same_seed_same_metrics():
    def run():
        state = sac.init(jax.random.key(42), SPEC, sac.SACConfig())
        out = []
        for i in range(4):
            state, m = sac.update(state, make_batch(i), jnp.ones(B), jax.random.key(i))
            out.append({k: float(v) for k, v in m.items()})
        return out

    assert run() == run()


@pytest.mark.slow
def test_update_traces_once():
    traces = []

    def counted(*args):
        traces.append(1)
        return sac.update_body(*args)

    update = jax.jit(counted)
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig())
    for i in range(4):
        state, _ = update(state, make_batch(i), jnp.full(B, 0.5 * i), jax.random.key(i))
    assert len(traces) == 1
    # the module's own jitted update: feeding its output back in adds no cache entry
    if hasattr(sac.update, "_cache_size"):
        state, _ = sac.update(state, make_batch(0), jnp.ones(B), jax.random.key(0))
        size = sac.update._cache_size()
        for i in range(3):
            state, _ = sac.update(state, make_batch(i), jnp.ones(B), jax.random.key(i))
        assert sac.update._cache_size() == size


def test_act_shapes_and_greedy():
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig())
    obs = make_batch(0).obs
    assert sac.act(state, obs[0], jax.random.key(0), False).shape == ()
    actions = sac.act(state, obs, jax.random.key(0), True)
    assert actions.shape == (B,) and actions.dtype == jnp.int32
    probs, _ = sac.policy(state, obs)
    np.testing.assert_array_equal(actions, np.argmax(probs, axis=1))
    sampled = np.stack([sac.act(state, obs, jax.random.key(k), False) for k in range(20)])
    assert ((0 <= sampled) & (sampled < 3)).all() and len(np.unique(sampled)) > 1


def test_bad_batch_shape_raises():
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig())
    batch = make_batch(0)._replace(reward=np.zeros((B, 1), np.float32))
    with pytest.raises(ValueError, match="batch.reward"):
        sac.update(state, batch, jnp.ones(B), jax.random.key(0))
    with pytest.raises(ValueError, match="weight"):
        sac.update(state, make_batch(0), jnp.ones(B + 1), jax.random.key(0))


@pytest.mark.parametrize("field, value", [("tau", 0.0), ("gamma", 1.5), ("batch_size", 0),
                                          ("target_entropy_scale", 2.0), ("encoder", "mlp")])
def test_bad_config_raises(field, value):
    with pytest.raises(ValueError, match=field):
        sac.SACConfig(**{field: value})


def test_config_is_frozen_with_table_4_5_defaults():
    c = sac.SACConfig()
    assert (c.buffer_size, c.batch_size, c.gamma, c.q_lr, c.target_entropy_scale,
            c.learning_starts, c.tau, c.update_frequency) == (10_000, 256, 0.99, 2e-3, 0.4, 400,
                                                              0.05, 1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.gamma = 0.9


# ----------------------------------------------------------------------------- learning
@pytest.mark.slow
def test_sac_solves_empty_5x5():
    from _helpers import empty_5x5, greedy_return, train_sac

    state, history = train_sac(empty_5x5(), sac.SACConfig(), seed=0, total_steps=2500)
    assert all(np.isfinite(list(m.values())).all() for m in history)
    ret, success = greedy_return(
        empty_5x5(), lambda o: int(sac.act(state, o, jax.random.key(0), True)), seed=100,
        episodes=5,
    )
    assert success == 1.0 and ret > 0.9  # optimal is 1 - 0.9 * 5 / 100 = 0.955


def test_act_rejects_wrong_obs_shape():
    state = sac.init(jax.random.key(0), SPEC, sac.SACConfig())
    with pytest.raises(ValueError, match="obs must have shape"):
        sac.act(state, np.zeros((7, 3), np.uint8), jax.random.key(0), False)


@pytest.mark.slow
def test_update_vmaps_over_agents():
    # the trainer may stack one state per task and vmap the update (DESIGN.md: vmap over tasks)
    states = [sac.init(jax.random.key(i), SPEC, sac.SACConfig()) for i in range(2)]
    batches = [make_batch(i) for i in range(2)]
    stack = lambda xs: jax.tree.map(lambda *a: jnp.stack(a), *xs)  # noqa: E731
    weights = jnp.stack([jnp.ones(B), jnp.zeros(B)])  # agent 1 gets an all-zero (no-op) batch
    vstate, vmetrics = jax.vmap(sac.update)(stack(states), stack(batches), weights,
                                            jax.random.split(jax.random.key(0), 2))
    s0, m0 = sac.update(states[0], batches[0], jnp.ones(B), jax.random.key(0))
    np.testing.assert_allclose(vmetrics["qf_loss"][0], m0["qf_loss"], rtol=1e-5)
    for a, b, c in zip(jax.tree.leaves(s0), jax.tree.leaves(vstate), jax.tree.leaves(states[1])):
        np.testing.assert_allclose(b[0], a, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(b[1], c)


@pytest.mark.parametrize("discount", [False, True])
def test_td_errors_are_the_rows_of_the_first_critics_loss(discount):
    # mean(delta ** 2) is the qf1 loss the update reports (before its step), so delta is the
    # error of Q1 against the very target its loss fits, row by row
    config = sac.SACConfig(hidden_sizes=(16,), batch_size=B)
    state = sac.init(jax.random.key(0), SPEC, config)
    for s in range(3):  # the target critics apart from the online ones
        state, _ = sac.update(state, make_batch(10 + s), np.ones(B, np.float32), jax.random.key(s))
    batch = make_batch(1)
    if discount:
        batch = batch._replace(discount=np.full(B, 0.5, np.float32))
    delta = np.asarray(sac.td_errors(state, batch), np.float64)
    _, metrics = sac.update(state, batch, np.ones(B, np.float32), jax.random.key(0))
    assert np.mean(delta ** 2) == pytest.approx(float(metrics["qf1_loss"]), rel=1e-5)
    # a row's reward moves its target and so its error, one for one, and no other row's
    moved = batch._replace(reward=batch.reward + np.eye(B, dtype=np.float32)[2])
    shift = np.asarray(sac.td_errors(state, moved), np.float64) - delta
    np.testing.assert_allclose(shift, -np.eye(B)[2], atol=1e-5)
