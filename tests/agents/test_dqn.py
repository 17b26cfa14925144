"""Double/dueling n-step DQN: the target and loss against a recomputation, per-sample weights,
the zero-weight no-op, exploration, and a run of the trainer with it (the learner registry)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jax.flatten_util import ravel_pytree

from otshare.agents import dqn
from otshare.agents.batch import Batch
from otshare.agents.networks import EnvSpec

SPEC = EnvSpec(obs_shape=(4,), n_actions=3, obs_kind="vector", obs_scale=(1.0,))
CFG = dqn.DQNConfig(hidden_sizes=(8,), batch_size=5, buffer_size=10, tau=0.5)


def _batch(seed=0, b=5, discount=True):
    rng = np.random.default_rng(seed)
    return Batch(rng.normal(size=(b, 4)).astype(np.float32), rng.integers(0, 3, b).astype(np.int32),
                 rng.normal(size=b).astype(np.float32), rng.normal(size=(b, 4)).astype(np.float32),
                 (rng.random(b) < 0.3).astype(np.float32),
                 (0.9 ** rng.integers(1, 4, b)).astype(np.float32) if discount else None)


def _warm(config=CFG):
    state = dqn.init(jax.random.key(0), SPEC, config)
    for s in range(3):  # online and target networks apart
        state, _ = dqn.update(state, _batch(10 + s), np.ones(5, np.float32), jax.random.key(0))
    return state


@pytest.mark.parametrize("double", [True, False])
@pytest.mark.parametrize("dueling", [True, False])
@pytest.mark.parametrize("huber", [True, False])
@pytest.mark.parametrize("alpha", [0.0, 0.9])
def test_loss_and_target_match_a_float64_recomputation(double, dueling, huber, alpha):
    config = dataclasses.replace(CFG, double=double, dueling=dueling, huber=huber,
                                 advantage_learning=alpha)
    state = _warm(config)
    batch, w = _batch(1), np.array([1.0, 0.5, 0.0, 2.0, 1.0], np.float32)

    def q(params, obs):  # the network by hand: Dense-relu-Dense (+ dueling combination)
        p = jax.tree.map(lambda x: np.asarray(x, np.float64), params)["params"]["MLP_0"]
        h = np.maximum(np.asarray(obs, np.float64) @ p["Dense_0"]["kernel"] + p["Dense_0"]["bias"], 0)
        out = h @ p["Dense_1"]["kernel"] + p["Dense_1"]["bias"]
        if not dueling:
            return out
        return out[:, :1] + out[:, 1:] - out[:, 1:].mean(axis=1, keepdims=True)

    online, target = dqn.params_tree(state), dqn.params_tree(state, target=True)
    nxt_online, nxt_target = q(online, batch.next_obs), q(target, batch.next_obs)
    pick = np.argmax(nxt_online if double else nxt_target, axis=1)
    y = batch.reward + batch.discount * (1 - batch.terminated) * nxt_target[np.arange(5), pick]
    at_s = q(target, batch.obs)  # advantage learning: minus alpha times the target's gap at s
    y = y - alpha * (at_s.max(axis=1) - at_s[np.arange(5), batch.action])
    err = q(online, batch.obs)[np.arange(5), batch.action] - y
    per = np.where(np.abs(err) <= 1, 0.5 * err ** 2, np.abs(err) - 0.5) if huber else 0.5 * err ** 2
    _, metrics = dqn.update(state, batch, w, jax.random.key(0))
    assert float(metrics["q_loss"]) == pytest.approx(np.mean(w * per), rel=1e-5)
    assert float(metrics["target_q"]) == pytest.approx(np.mean(y), rel=1e-5, abs=1e-6)
    # the TD errors a rule reads (needs td_errors) are the same errors, per row
    np.testing.assert_allclose(dqn.td_errors(state, batch), err, rtol=1e-4, atol=1e-5)


def _loss(state, params, batch, w):
    """The Huber loss of the update at ``params`` (targets from ``state``), written again."""
    swapped = state.replace(q_params=params)
    q_a = jnp.take_along_axis(dqn.q_values(swapped, batch.obs)[0], batch.action[:, None], -1)[:, 0]
    nxt = dqn.td_target(dqn.q_values(state, batch.next_obs)[0],
                        dqn._q(state.q_target_params, batch.next_obs, SPEC, state.config),
                        batch.reward, batch.terminated, batch.discount, True)
    return jnp.mean(jnp.asarray(w, jnp.float32) * optax.huber_loss(q_a - nxt, delta=1.0))


def _leafwise_reference(config, steps, w):
    """``steps`` updates by optax's clipped Adam run leaf by leaf on flax's parameter tree, on
    the loss written again, with the target moved every ``target_network_frequency`` steps:
    the online and target trees after each step."""
    state = dqn.init(jax.random.key(0), SPEC, config)
    tx = optax.chain(optax.clip_by_global_norm(config.max_grad_norm),
                     optax.adam(config.learning_rate, eps=config.adam_eps))
    online, target = dqn.params_tree(state), dqn.params_tree(state, target=True)
    opt, out = tx.init(online), []
    for s in range(steps):
        batch = _batch(10 + s)
        as_state = state.replace(q_params=ravel_pytree(online)[0],
                                 q_target_params=ravel_pytree(target)[0])
        grads = jax.grad(lambda p: _loss(as_state, ravel_pytree(p)[0], batch, w))(online)
        updates, opt = tx.update(grads, opt, online)
        online = optax.apply_updates(online, updates)
        if (s + 1) % config.target_network_frequency == 0:  # Polyak: (1 - tau) old + tau new
            target = jax.tree.map(lambda t, p: (1 - config.tau) * t + config.tau * p, target,
                                  online)
        out.append((online, target))
    return out


@pytest.mark.parametrize("frequency, max_norm, tau", [(1, 10.0, 0.2), (2, 1e-2, 1.0),
                                                      (1, 10.0, 0.5)])
def test_the_update_takes_clipped_adam_steps_on_that_loss(frequency, max_norm, tau):
    # Four updates from init against the leaf-by-leaf reference, with per-sample weights, one of
    # them 0: the moments, the step count, the Polyak target and its frequency are checked at
    # every step; with max_norm 1e-2 every gradient is clipped (its norm is about 0.7). A tau
    # other than 0.5 tells the Polyak step's two networks apart (at 0.5 they weigh the same),
    # and tau 1 with a frequency of 2 is a hard copy every other update.
    config = dataclasses.replace(CFG, target_network_frequency=frequency, max_grad_norm=max_norm,
                                 tau=tau)
    w = np.array([1.0, 0.5, 0.0, 2.0, 1.0], np.float32)
    got = dqn.init(jax.random.key(0), SPEC, config)
    for s, (online, target) in enumerate(_leafwise_reference(config, 4, w)):
        got, _ = dqn.update(got, _batch(10 + s), w, jax.random.key(0))
        assert int(got.step) == s + 1
        np.testing.assert_allclose(got.q_params, ravel_pytree(online)[0], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(got.q_target_params, ravel_pytree(target)[0],
                                   rtol=1e-5, atol=1e-6)


def test_restore_ravels_a_checkpoint_written_with_trees():
    # the layout before 2026-12-21: stacked states whose parameters, target and Adam moments
    # are flax trees; restore gives the raveled states exactly, and leaves raveled ones as
    # they are
    from otshare.train.steps import stack

    states = [_warm() for _ in range(2)]
    new = stack(states)

    def as_trees(state):
        tree = lambda v: dqn.params_tree(state.replace(q_params=v))  # noqa: E731
        return state.replace(
            q_params=tree(state.q_params), q_target_params=tree(state.q_target_params),
            opt_state=jax.tree.map(lambda x: tree(x) if x.shape == state.q_params.shape else x,
                                   state.opt_state))

    old = stack([as_trees(s) for s in states])
    assert isinstance(old.q_params, dict)
    restored = dqn.restore(old)
    for a, b in zip(jax.tree.leaves(restored), jax.tree.leaves(new), strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(jax.tree.leaves(dqn.restore(new)), jax.tree.leaves(new), strict=True):
        np.testing.assert_array_equal(a, b)


def test_an_all_zero_weight_is_a_no_op():
    state = _warm()
    new, _ = dqn.update(state, _batch(4), np.zeros(5, np.float32), jax.random.key(0))
    for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(state)):
        np.testing.assert_array_equal(a, b)


def test_exploration_falls_linearly_and_greedy_is_the_argmax():
    config = dataclasses.replace(CFG, epsilon_start=1.0, epsilon_end=0.0, exploration_updates=4)
    state = dqn.init(jax.random.key(0), SPEC, config)
    obs = np.random.default_rng(0).normal(size=(2000, 4)).astype(np.float32)
    best = np.argmax(np.asarray(dqn.q_values(state, obs)[0]), axis=1)
    sampled = np.asarray(dqn.act(state, obs, jax.random.key(1), False))
    assert 0.25 < np.mean(sampled == best) < 0.42  # epsilon 1: uniform over 3 actions
    np.testing.assert_array_equal(np.asarray(dqn.act(state, obs, jax.random.key(1), True)), best)
    state = state.replace(step=jnp.asarray(2))
    assert float(dqn.epsilon(config, state.step)) == pytest.approx(0.5)
    state = state.replace(step=jnp.asarray(10))
    np.testing.assert_array_equal(np.asarray(dqn.act(state, obs, jax.random.key(1), False)), best)


@pytest.mark.slow
def _two_room_run(total_steps):
    """A short `full`-sharing DQN run on the two rooms, evaluated every 100 steps."""
    from otshare.config import TrainConfig

    return TrainConfig(tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"), algo="dqn",
                       sharing="full", total_steps=total_steps, eval_every=100, eval_episodes=1,
                       engine="python",  # the host path's run state is read back
                       dqn=dqn.DQNConfig(buffer_size=300, batch_size=16, learning_starts=40,
                                         exploration_updates=100))


def test_the_trainer_runs_dqn_through_the_registry_and_it_shares(tmp_path):
    from otshare.train import train
    from otshare.train.run_dir import read_rows

    config = _two_room_run(400)
    train(config, tmp_path / "run", progress=False)
    rows = read_rows(tmp_path / "run" / "metrics.csv")
    assert len(rows) == 4 and set(dqn.METRIC_NAMES) <= set(rows[0])
    assert all(float(r["share_weight"]) == 1.0 for r in rows)
    assert float(rows[-1]["epsilon"]) < 1.0


def test_a_checkpoint_with_tree_parameters_is_resumed_and_played_raveled(tmp_path):
    # a run's checkpoint rewritten as an earlier otshare pickled it (checkpoint.pkl), in the
    # layout before 2026-12-21 (trees per task, stacked): read with allow_pickle, the trainer's
    # load_state and the policy loader both hand on the raveled states
    import pickle

    from otshare.train import train
    from otshare.train.policy import load_learner_state
    from otshare.train.run_dir import PICKLED_VERSION, RunPaths
    from otshare.train.state import load_state

    config = _two_room_run(200)
    train(config, tmp_path / "run", progress=False)
    paths = RunPaths(tmp_path / "run")
    state = load_state(paths, config, None)
    new = state.learners
    unravel = dqn._unravel(new.spec, new.config)
    size = new.q_params.shape[-1]
    trees = jax.tree.map(lambda x: jax.vmap(unravel)(x) if x.shape[-1:] == (size,) else x,
                         new, is_leaf=lambda x: isinstance(x, jax.Array))
    assert isinstance(trees.q_params, dict) and isinstance(trees.opt_state[1][0].mu, dict)
    payload = dict(vars(state), learners=jax.device_get(trees), key=np.asarray(state.key),
                   envs=None, version=PICKLED_VERSION)
    paths.pickled_checkpoint.write_bytes(pickle.dumps(payload))
    paths.checkpoint.unlink()
    resumed = load_state(paths, config, None, allow_pickle=True).learners
    for a, b in zip(jax.tree.leaves(resumed), jax.tree.leaves(new), strict=True):
        np.testing.assert_array_equal(a, b)
    _, one = load_learner_state(tmp_path / "run", 1, allow_pickle=True)
    np.testing.assert_array_equal(one.q_params, new.q_params[1])


def test_double_dqn_picks_with_the_online_network_and_values_with_the_target():
    online = jnp.array([[1.0, 3.0], [5.0, 0.0]])  # picks action 1, then action 0
    target = jnp.array([[2.0, 0.5], [1.0, 4.0]])
    r, d = jnp.array([1.0, 0.0]), jnp.array([0.0, 0.0])
    np.testing.assert_allclose(dqn.td_target(online, target, r, d, 0.5, True), [1.25, 0.5])
    np.testing.assert_allclose(dqn.td_target(online, target, r, d, 0.5, False), [2.0, 2.0])


def test_a_state_with_tree_parameters_is_refused_with_a_message():
    # DQN states written before 2026-12-21 kept the parameters as flax's tree
    state = dqn.init(jax.random.key(0), SPEC, CFG)
    old = state.replace(q_params=dqn.params_tree(state))
    with pytest.raises(ValueError, match="as a tree"):
        dqn.q_values(old, np.zeros((2, 4), np.float32))
    # the tree is the one the network was built with, and ravels back to the state's vector
    from otshare.agents.networks import init_network


    tree = dqn.params_tree(state)
    built = init_network(dqn._q_net(SPEC, CFG), jax.random.key(0))
    assert jax.tree.structure(tree) == jax.tree.structure(built)
    np.testing.assert_array_equal(ravel_pytree(tree)[0], state.q_params)
