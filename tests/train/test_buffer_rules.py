"""Replay buffers and sharing rules."""

import gymnasium as gym
import numpy as np
import pytest

import otshare.envs  # noqa: F401
from otshare.sharing import RULES, SharingConfig, make_rule
from otshare.sharing.rules import ot_weight
from otshare.train.buffer import Transitions, add, init_buffers, sample


def _step(n, value):
    obs = np.full((n, 2, 2, 3), value, np.uint8)
    return Transitions(obs, np.full(n, value, np.int32), np.full(n, value, np.float32), obs,
                       np.zeros(n, np.float32), np.full((n, 2), value, np.float32))


def test_buffer_is_a_ring_per_task():
    buf = init_buffers(2, 3, (2, 2, 3), np.uint8)
    for v in range(5):
        buf = add(buf, _step(2, v))
    assert buf.size == 3 and buf.cursor == 2
    assert sorted(buf.data.action[0].tolist()) == [2, 3, 4]  # 0 and 1 were overwritten
    batch = sample(buf, np.array([1, 0, 1]), 8, np.random.default_rng(0))
    assert batch.obs.shape == (3, 8, 2, 2, 3) and batch.action.shape == (3, 8)
    assert set(batch.action.ravel().tolist()) <= {2, 3, 4}


def test_sampling_empty_buffers_is_an_error():
    with pytest.raises(ValueError, match="empty"):
        sample(init_buffers(1, 4, (1,), np.float32), np.array([0]), 2, np.random.default_rng(0))


def test_ot_weight_clips_and_handles_zero():
    assert ot_weight(1.0, 2.0, 1.0) == 0.5
    assert ot_weight(3.0, 2.0, 1.0) == 1.0
    assert ot_weight(3.0, 2.0, 2.0) == 1.5
    assert ot_weight(0.5, 0.0, 1.0) == 1.0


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


@pytest.mark.parametrize("distance", ["sliced", "sinkhorn", "exact"])
def test_ot_rule_near_one_for_identical_tasks_and_lower_for_different(distance):
    rule = make_rule("ot", SharingConfig(distance=distance))
    rng = np.random.default_rng(0)
    pool = _random_obs("OTShare/EmptyRoom-TopLeft-v0", 3000, seed=1)
    other_pool = _random_obs("OTShare/MultiColorRoom-v0", 3000, seed=2, n_goals=6)
    same, diff = [], []
    for _ in range(5):
        a, p, s = (pool[rng.integers(len(pool), size=256)] for _ in range(3))
        o = other_pool[rng.integers(len(other_pool), size=256)]
        same.append(rule(a, p, s, rng).weight)
        diff.append(rule(a, p, o, rng).weight)
    assert np.mean(same) > 0.85
    assert np.mean(diff) < 0.75 * np.mean(same)


def test_none_and_full_rules():
    x = np.zeros((4, 3), np.float32)
    rng = np.random.default_rng(0)
    assert make_rule("none")(x, x, x, rng).weight == 0.0
    assert make_rule("full")(x, x, x, rng).weight == 1.0
    assert set(RULES) == {"none", "full", "ot"}
    with pytest.raises(ValueError, match="sharing rule must be one of"):
        make_rule("half")
