"""The gradient alignment a rule that needs ``alignment`` is given (``ReplaySteps.alignment``),
on hand-built DQN batches whose answer is known: a shared batch that is the receiver's own batch
aligns fully (cosine 1), one whose TD errors are the own batch's negated pulls exactly against it
(cosine -1); and the align rule's weight is 1 and 0 on them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from otshare.agents import dqn
from otshare.agents.networks import EnvSpec
from otshare.sharing import decide, make_rule, rule_inputs
from otshare.train.steps import replay_steps

N_TASKS, B, OBS = 2, 16, 6


def _setup():
    spec = EnvSpec(obs_shape=(OBS,), n_actions=3, obs_kind="vector")
    config = dqn.DQNConfig(huber=False)
    keys = jax.random.split(jax.random.key(0), N_TASKS)
    states = jax.tree.map(lambda *xs: jnp.stack(xs), *[dqn.init(k, spec, config) for k in keys])
    rng = np.random.default_rng(0)

    def batch():
        return dqn.Batch(rng.normal(size=(N_TASKS, B, OBS)).astype(np.float32),
                         rng.integers(0, 3, size=(N_TASKS, B)).astype(np.int32),
                         rng.normal(size=(N_TASKS, B)).astype(np.float32),
                         rng.normal(size=(N_TASKS, B, OBS)).astype(np.float32),
                         np.zeros((N_TASKS, B), np.float32), None)

    return states, batch


def _mirrored(states, own: dqn.Batch) -> dqn.Batch:
    """``own`` with each reward moved so that its TD error ``Q(s, a) - y`` changes sign."""
    out = []
    for i in range(N_TASKS):
        state = jax.tree.map(lambda x: x[i], states)
        b = jax.tree.map(lambda x: None if x is None else x[i], own)
        q = np.asarray(dqn.q_values(state, b.obs)[0])[np.arange(B), b.action]
        nxt_online = np.asarray(dqn.q_values(state, b.next_obs)[0])
        nxt_target = np.asarray(dqn._q(state.q_target_params, b.next_obs, state.spec,
                                       state.config))
        y = np.asarray(dqn.td_target(nxt_online, nxt_target, b.reward, b.terminated,
                                     state.config.gamma, state.config.double))
        out.append(b.reward + 2.0 * (q - y))  # y' = 2 Q - y: error -(Q - y)
    return own._replace(reward=np.stack(out).astype(np.float32))


def test_own_batch_aligns_fully_and_the_mirrored_batch_pulls_against_it():
    states, batch = _setup()
    own, second = batch(), batch()
    mirrored = _mirrored(states, own)
    shared = jax.tree.map(lambda a, b: None if a is None else np.stack([a, b]), own, mirrored)
    cos_self, cos_share = (np.asarray(x) for x in
                           replay_steps(dqn).alignment(states, own, second, shared))
    assert cos_self.shape == (N_TASKS,) and cos_share.shape == (N_TASKS, 2)
    np.testing.assert_allclose(cos_share[:, 0], 1.0, atol=1e-5)  # the own batch itself
    np.testing.assert_allclose(cos_share[:, 1], -1.0, atol=1e-5)  # errors negated
    assert np.all(np.abs(cos_self) < 1 - 1e-3)  # another own batch: not the same gradient
    rule = make_rule("align")
    assert rule.needs == {"alignment"}
    empty = np.zeros((4, 0, 0), np.float32)
    k = 2 * N_TASKS  # pairs p = s * n + i: the same batch for s = 0, the mirrored for s = 1
    inputs = rule_inputs(empty, empty, empty, receiver=np.tile(np.arange(N_TASKS), 2),
                         other=np.tile(np.arange(N_TASKS), 2), align_self=np.tile(cos_self, 2),
                         align_share=cos_share.T.reshape(k))
    dec = decide(rule, inputs, np.random.default_rng(0))
    np.testing.assert_allclose(dec.weight, [1, 1, 0, 0], atol=1e-5)
    np.testing.assert_allclose(dec.d_share, 1 - cos_share.T.reshape(k))


@pytest.mark.parametrize("cos_self, cos_share, want", [
    (0.5, 0.5, 1.0), (0.5, 0.25, 0.5), (0.5, -0.3, 0.0), (0.01, 0.05, 0.5), (0.2, 0.9, 1.0)])
def test_align_weight_divides_by_the_own_alignment_floored_and_clips(cos_self, cos_share, want):
    from otshare.sharing.align import align_weight

    assert align_weight(np.array([cos_self]), np.array([cos_share]), 0.1, 1.0)[0] == \
        pytest.approx(want)
