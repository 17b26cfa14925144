"""Replay buffers and sharing rules."""

import gymnasium as gym
import numpy as np
import pytest

import otshare.envs  # noqa: F401
from otshare.sharing import RULES, OTConfig, decide, make_rule, rule_inputs
from otshare.sharing.ot import ot_weight
from otshare.train.buffer import Transitions, add, init_buffers, sample, sample_field


def _step(n, value):
    obs = np.full((n, 2, 2, 3), value, np.uint8)
    return Transitions(obs, np.full(n, value, np.int32), np.full(n, value, np.float32), obs,
                       np.zeros(n, np.float32), np.full((n, 2), value, np.float32),
                       np.zeros((n, 0), np.float32))


def test_buffer_is_a_ring_per_task():
    buf = init_buffers(2, 3, (2, 2, 3), np.uint8)
    for v in range(5):
        buf = add(buf, _step(2, v))
    assert buf.size == 3 and buf.cursor == 2
    assert sorted(buf.data.action[0].tolist()) == [2, 3, 4]  # 0 and 1 were overwritten
    batch = sample(buf, np.array([1, 0, 1]), 8, np.random.default_rng(0))
    assert batch.obs.shape == (3, 8, 2, 2, 3) and batch.action.shape == (3, 8)
    assert set(batch.action.ravel().tolist()) <= {2, 3, 4}


def test_sample_field_gathers_the_same_rows_as_sample():
    buf = init_buffers(2, 16, (2, 2, 3), np.uint8)
    for v in range(16):
        buf = add(buf, _step(2, v))
    buf.data.obs[1] += 100  # tell the tasks apart
    tasks = np.array([1, 0, 1])
    full = sample(buf, tasks, 8, np.random.default_rng(4))
    obs = sample_field(buf, "obs", tasks, 8, np.random.default_rng(4))
    pos = sample_field(buf, "position", tasks, 8, np.random.default_rng(4))
    np.testing.assert_array_equal(obs, full.obs)
    np.testing.assert_array_equal(pos, full.position)
    assert obs[0].min() >= 100 and obs[1].max() < 100
    with pytest.raises(ValueError, match="empty"):
        sample_field(init_buffers(1, 4, (1,), np.float32), "obs", np.array([0]), 2,
                     np.random.default_rng(0))


def test_sampling_empty_buffers_is_an_error():
    with pytest.raises(ValueError, match="empty"):
        sample(init_buffers(1, 4, (1,), np.float32), np.array([0]), 2, np.random.default_rng(0))


def test_ot_weight_clips_and_handles_zero():
    np.testing.assert_array_equal(
        ot_weight([1.0, 3.0, 0.5, 0.0], [2.0, 2.0, 0.0, 0.0], 1.0), [0.5, 1.0, 1.0, 1.0]
    )
    assert ot_weight(3.0, 2.0, 2.0) == 1.5


def test_batched_sliced_rule_equals_the_per_pair_kernel():
    # One projection of all pairs must give sliced_wasserstein_sorted of each pair.
    from otshare.ot import random_directions, sliced_wasserstein_sorted

    data = np.random.default_rng(3).normal(size=(3, 4, 64, 10)).astype(np.float32)
    own, own_second, shared = data[0], data[1], data[2] + 1.0
    dec = decide(make_rule("ot", OTConfig(n_projections=20)),
                 rule_inputs(own, own_second, shared), np.random.default_rng(7))
    theta = random_directions(20, 10, np.random.default_rng(7), dtype=np.float32)
    for i in range(4):
        assert dec.d_self[i] == pytest.approx(
            sliced_wasserstein_sorted(own[i], own_second[i], theta), rel=1e-5)
        assert dec.d_share[i] == pytest.approx(
            sliced_wasserstein_sorted(own[i], shared[i], theta), rel=1e-5)
    np.testing.assert_allclose(dec.weight, np.minimum(dec.d_self / dec.d_share, 1.0))


def _random_obs(env_id, n, seed, **kwargs):
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = []
    while len(out) < n:
        out.append(obs.reshape(-1).astype(np.float32))
        obs, _, term, trunc, _ = env.step(int(rng.integers(3)))
        if term or trunc:
            obs, _ = env.reset()
    return np.stack(out)


@pytest.mark.slow
@pytest.mark.parametrize("distance", ["sliced", "sinkhorn", "exact"])
def test_ot_rule_near_one_for_identical_tasks_and_lower_for_different(distance):
    rule = make_rule("ot", OTConfig(distance=distance))
    rng = np.random.default_rng(0)
    pool = _random_obs("OTShare/EmptyRoom-TopLeft-v0", 3000, seed=1)
    other_pool = _random_obs("OTShare/MultiColorRoom-v0", 3000, seed=2, n_goals=6)
    same, diff = [], []
    for _ in range(5):
        a, p, s = (pool[rng.integers(len(pool), size=(1, 256))] for _ in range(3))
        o = other_pool[rng.integers(len(other_pool), size=(1, 256))]
        same.append(decide(rule, rule_inputs(a, p, s), rng).weight[0])
        diff.append(decide(rule, rule_inputs(a, p, o), rng).weight[0])
    assert np.mean(same) > 0.85
    assert np.mean(diff) < 0.75 * np.mean(same)


def test_none_and_full_rules():
    x = np.zeros((2, 4, 3), np.float32)
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(decide(make_rule("none"), rule_inputs(x, x, x), rng).weight,
                                  [0.0, 0.0])
    np.testing.assert_array_equal(decide(make_rule("full"), rule_inputs(x, x, x), rng).weight,
                                  [1.0, 1.0])
    assert set(RULES) == {"none", "full", "ot", "cds", "oracle", "align", "agree"}
    with pytest.raises(ValueError, match="sharing rule must be one of"):
        make_rule("half")


def test_direction_pool_option_gives_unit_directions_and_a_close_estimate():
    from otshare.sharing.ot import direction_source

    rng = np.random.default_rng(0)
    draw = direction_source(OTConfig(n_projections=50, direction_pool=4096))
    theta, norms = draw(10, rng)
    assert theta.shape == (10, 50)
    np.testing.assert_allclose(np.linalg.norm(theta, axis=0), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(norms, 1.0)
    assert len({tuple(c) for c in theta.T}) == 50  # distinct directions within an update
    # The pooled estimator averages to the fresh one (same data, many updates).
    data = np.random.default_rng(1).normal(size=(3, 1, 128, 10)).astype(np.float32)
    data[2] += 0.5
    fresh = make_rule("ot", OTConfig())
    pooled = make_rule("ot", OTConfig(direction_pool=4096))
    f = np.mean([decide(fresh, rule_inputs(*data), rng).d_share[0] for _ in range(200)])
    p = np.mean([decide(pooled, rule_inputs(*data), rng).d_share[0] for _ in range(200)])
    assert p == pytest.approx(f, rel=0.03)


@pytest.mark.parametrize("filled", [5, 8, 13])  # part full, just full, wrapped round
def test_every_filled_slot_is_drawn(filled):
    capacity = 8
    buf = init_buffers(2, capacity, (2, 2, 3), np.uint8)
    for v in range(filled):
        buf = add(buf, _step(2, v))
    rng = np.random.default_rng(0)
    drawn = np.concatenate([sample(buf, np.array([0, 1]), 64, rng).action.ravel()
                            for _ in range(20)])
    # the values still stored: the last min(filled, capacity) ones, the newest included
    assert set(drawn.tolist()) == set(range(max(0, filled - capacity), filled))
    field = np.concatenate([sample_field(buf, "action", np.array([1]), 64, rng).ravel()
                            for _ in range(20)])
    assert set(field.tolist()) == set(range(max(0, filled - capacity), filled))


def _translated(k=2, b=64, f=5, seed=11):
    """Anchor batches X, and X moved by t and by 2t: along any direction the 1-D distance of a
    translation is |theta . t| exactly, so D(X, X + 2t) = 2 D(X, X + t) for every distance."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(k, b, f)).astype(np.float32)
    t = np.zeros(f, np.float32)
    t[1] = 0.5
    return x, x + t, x + 2 * t, float(np.linalg.norm(t))


@pytest.mark.parametrize("max_weight, want", [(3.0, 2.0), (1.5, 1.5), (1.0, 1.0)])
def test_ot_weight_is_clipped_at_the_configured_max_weight(max_weight, want):
    # D_self = D(X, X + 2t) is twice D_share = D(X, X + t): the weight is 2, up to max_weight
    own, near, far, _ = _translated()
    dec = decide(make_rule("ot", OTConfig(max_weight=max_weight)),
                 rule_inputs(own, far, near), np.random.default_rng(0))
    np.testing.assert_allclose(dec.d_self / dec.d_share, 2.0, rtol=1e-4)
    np.testing.assert_allclose(dec.weight, want, rtol=1e-4)


def test_max_sliced_rule_measures_d_share_on_the_other_tasks_batch():
    # D_self on (own, own_second), D_share on (own, shared), each the kernel with the seed
    # the rule draws for its pair from the round's generator
    from otshare.ot import max_sliced_wasserstein

    own, near, far, norm = _translated()
    config = OTConfig(distance="max_sliced", n_projections=8)
    dec = decide(make_rule("ot", config), rule_inputs(own, near, far), np.random.default_rng(5))
    rng = np.random.default_rng(5)
    for i in range(len(own)):
        kw = dict(n_candidates=8, n_iter=20, seed=int(rng.integers(2**31)))
        assert dec.d_self[i] == pytest.approx(max_sliced_wasserstein(own[i], near[i], **kw))
        assert dec.d_share[i] == pytest.approx(max_sliced_wasserstein(own[i], far[i], **kw))
        # the max over directions of |theta . t| is |t| (2|t| for the far batch), from below
        assert 0.9 * norm <= dec.d_self[i] <= norm * (1 + 1e-5)
        assert 1.8 * norm <= dec.d_share[i] <= 2 * norm * (1 + 1e-5)
    np.testing.assert_allclose(dec.weight, dec.d_self / dec.d_share)
    assert (dec.weight < 0.6).all()  # the farther partner gets about half the weight
