"""State visitation: hand-computed cases, normalisation, OT conversion, heatmaps and preview."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import otshare.envs  # noqa: F401
from otshare.envs.preview import preview
from otshare.envs.visitation import (
    random_policy,
    save_heatmaps,
    state_visitation,
    to_points_weights,
)

L, R, F = 0, 1, 2
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def scripted(actions):
    it = iter(actions)
    return lambda obs: next(it)


def test_always_forward_matches_hand_computation():
    # From (3, 3) facing up: (3, 2), (3, 1), then three bumps into the wall; truncated after 5 steps.
    env = gym.make("OTShare/EmptyRoom-TopLeft-v0", max_steps=5)
    vis = state_visitation(env, lambda obs: F, episodes=3, seed=0)
    expected = np.zeros((7, 7))
    expected[3, 2], expected[3, 1] = 1 / 5, 4 / 5
    np.testing.assert_allclose(vis.probs, expected, atol=1e-15)
    assert vis.counts[3, 1] == 12 and vis.counts.sum() == 15
    assert vis.episode_lengths.tolist() == [5, 5, 5] and vis.episode_returns.tolist() == [0, 0, 0]

    with_start = state_visitation(env, lambda obs: F, episodes=1, seed=0, include_start=True)
    expected[3, 3], expected[3, 2], expected[3, 1] = 1 / 6, 1 / 6, 4 / 6
    np.testing.assert_allclose(with_start.probs, expected, atol=1e-15)


def test_episodes_are_averaged_with_equal_weight():
    # Episode 1 reaches the right goal in 3 steps; episode 2 turns on the spot for 5 steps.
    env = gym.make("OTShare/Room-Right-v0", max_steps=5)
    vis = state_visitation(env, scripted([R, F, F, L, L, L, L, L]), episodes=2, seed=0)
    expected = np.zeros((7, 7))
    expected[3, 3] = (1 / 3 + 1) / 2
    expected[4, 3] = expected[5, 3] = (1 / 3) / 2
    np.testing.assert_allclose(vis.probs, expected, atol=1e-15)
    assert vis.counts[3, 3] == 6 and vis.episode_lengths.tolist() == [3, 5]
    assert vis.episode_returns[0] == pytest.approx(1 - 0.9 * 3 / 5) and vis.episode_returns[1] == 0
    assert vis.goals == ((5, 3, "green"),)


def test_random_policy_visitation_is_a_distribution_on_free_cells():
    env = gym.make("OTShare/MultiColorRoom-v0", n_goals=4)
    vis = state_visitation(env, random_policy(env.action_space, seed=1), episodes=10, seed=1)
    assert vis.shape == (8, 8) and vis.episodes == 10
    assert vis.probs.sum() == pytest.approx(1.0, abs=1e-12) and (vis.probs >= 0).all()
    assert vis.walls.sum() == 4 * 7 and (vis.probs[vis.walls] == 0).all()
    assert len(vis.goals) == 4


def test_visitation_is_reproducible():
    def run():
        env = gym.make("OTShare/MultiColorRoom-v0")
        return state_visitation(env, random_policy(env.action_space, seed=3), episodes=5, seed=3)

    a, b = run(), run()
    assert a.probs.tobytes() == b.probs.tobytes()
    assert a.episode_returns.tobytes() == b.episode_returns.tobytes()


def test_to_points_weights():
    env = gym.make("OTShare/EmptyRoom-TopLeft-v0", max_steps=5)
    vis = state_visitation(env, lambda obs: F, episodes=1, seed=0)
    points, weights = to_points_weights(vis)
    np.testing.assert_array_equal(points, [[3.0, 1.0], [3.0, 2.0]])
    np.testing.assert_allclose(weights, [0.8, 0.2])
    points, weights = to_points_weights(vis, drop_zero=False)
    assert points.shape == (49, 2) and weights.sum() == pytest.approx(1.0)


def test_visitation_argument_errors():
    env = gym.make("OTShare/EmptyRoom-TopLeft-v0")
    with pytest.raises(ValueError, match=r"episodes=0.*>= 1"):
        state_visitation(env, lambda obs: F, episodes=0)
    with pytest.raises(ValueError, match=r"MiniGridEnv"):
        state_visitation(gym.make("CartPole-v1"), lambda obs: 0, episodes=1)
    with pytest.raises(ValueError, match=r"Discrete"):
        random_policy(gym.spaces.Box(0, 1, (2,)))


def test_heatmaps_png_for_several_policies(tmp_path):
    visits = []
    for env_id in ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"):
        env = gym.make(env_id, max_steps=40)
        visits.append(state_visitation(env, random_policy(env.action_space, 0), episodes=3, seed=0))
    out = save_heatmaps(visits, tmp_path / "figs" / "heat.png", titles=["left", "right"], shared_scale=True)
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert save_heatmaps(visits[0], tmp_path / "one.png").read_bytes()[:8] == PNG_MAGIC
    with pytest.raises(ValueError, match=r"titles has 1 entries for 2"):
        save_heatmaps(visits, tmp_path / "bad.png", titles=["x"])


@pytest.mark.parametrize(
    ("task", "kwargs"),
    [("OTShare/EmptyRoom-BottomLeft-v0", {}), ("MultiColorRoom-v0", {"n_goals": 3, "target_color": "blue"})],
)
def test_preview_writes_png(tmp_path, task, kwargs):
    out = preview(task, episodes=3, seed=0, out=tmp_path / "p.png", **kwargs)
    assert out == tmp_path / "p.png" and out.read_bytes()[:8] == PNG_MAGIC


def test_preview_unknown_task_lists_registered_ids(tmp_path):
    with pytest.raises(ValueError, match=r"task='Nope-v0'.*OTShare/EmptyRoom-TopLeft-v0.*OTShare/Room-Right-v0"):
        preview("Nope-v0", episodes=1, seed=0, out=tmp_path / "p.png")
    with pytest.raises(ValueError, match=r"episodes=0"):
        preview("OTShare/Room-Left-v0", episodes=0, seed=0, out=tmp_path / "p.png")

