"""The count-based exploration bonus (``count_bonus``, :mod:`otshare.train.novelty`): what it
counts, that it reaches the stored reward and not the recorded episode return, and that its
counts survive a resume."""

import dataclasses

import numpy as np
import pytest

from otshare import checks
from otshare.agents.config import DQNConfig
from otshare.config import TrainConfig
from otshare.train import train
from otshare.train.novelty import count_bonus, new_counts, observation_hash

ROOMS = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")


def test_the_bonus_is_scale_over_root_visits_counted_per_task():
    counts = new_counts(2, bits=10)
    view = np.zeros((4, 3, 3), np.uint8)  # task 0: envs 0, 1; task 1: envs 2, 3; all equal
    first = count_bonus(counts, view, streams=2, scale=0.5)
    np.testing.assert_allclose(first, 0.5 / np.sqrt([2, 2, 2, 2]), rtol=1e-6)
    other = view.copy()
    other[3, 1, 1] = 7  # task 1's second env sees something new
    second = count_bonus(counts, other, streams=2, scale=0.5)
    np.testing.assert_allclose(second, 0.5 / np.sqrt([4, 4, 3, 1]), rtol=1e-6)
    assert counts.sum() == 8


def test_the_hash_tells_apart_observations_that_differ_in_one_byte_of_any_dtype():
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 11, size=(500, 7, 7, 3)).astype(np.uint8)
    changed = obs.copy()
    changed[np.arange(500), rng.integers(0, 7, 500), rng.integers(0, 7, 500), 0] += 1
    a, b = observation_hash(obs), observation_hash(changed)
    assert (a != b).mean() > 0.99
    np.testing.assert_array_equal(observation_hash(obs.astype(np.float32)),
                                  observation_hash(obs.astype(np.float32).copy()))


def _stored(scale: float, tmp_path, steps: int = 300):
    """A storage-only run (no update) of two rooms; its state at the end."""
    config = checks.unchecked(
        TrainConfig, tasks=ROOMS, sharing="none", algo="dqn", seed=3,
        total_steps=2 * steps, eval_every=steps, eval_episodes=1, engine="python",
        dqn=DQNConfig(buffer_size=1024, batch_size=4, learning_starts=10**6, n_step=1,
                      count_bonus=scale))
    seen = []
    train(config, tmp_path / f"run{scale}", progress=False,
          on_eval=lambda state, rows: seen.append(dataclasses.replace(state)))
    return seen[-1]


def test_every_stored_reward_carries_the_bonus_of_its_successor(tmp_path):
    scale, steps = 0.1, 300
    plain, bonus = _stored(0.0, tmp_path, steps), _stored(scale, tmp_path, steps)
    d0, d1 = plain.buffers.data, bonus.buffers.data
    np.testing.assert_array_equal(d0.next_obs[:, :steps], d1.next_obs[:, :steps])  # same steps
    for task in range(2):
        keys = [o.tobytes() for o in d1.next_obs[task, :steps]]
        visits = [keys[:r + 1].count(k) for r, k in enumerate(keys)]
        assert max(visits) > 3  # the rooms repeat views: the counts are exercised
        np.testing.assert_allclose(d1.reward[task, :steps] - d0.reward[task, :steps],
                                   scale / np.sqrt(visits), rtol=1e-5)
    assert bonus.visit_counts.sum() == 2 * steps and plain.visit_counts is None


def test_the_recorded_episode_returns_are_the_envs_rewards_alone(tmp_path, read_rows):
    steps = 400
    for scale in (0.0, 0.5):
        _stored(scale, tmp_path, steps)
    rows = [read_rows(tmp_path / f"run{s}" / "metrics.csv") for s in (0.0, 0.5)]
    returns = [[r["train_return"] for r in rs] for rs in rows]
    assert returns[0] == returns[1]


def test_a_run_with_the_bonus_resumes_to_the_uninterrupted_rows(tmp_path, read_rows,
                                                                kill_and_resume):
    config = TrainConfig(tasks=ROOMS, sharing="full", algo="dqn", seed=4, total_steps=2 * 96,
                         eval_every=32, eval_episodes=1,
                         dqn=DQNConfig(buffer_size=128, batch_size=8, learning_starts=16,
                                       num_envs=2, count_bonus=0.3))
    train(config, tmp_path / "whole", progress=False)
    kill_and_resume(config, tmp_path / "killed", 64)
    whole = read_rows(tmp_path / "whole" / "metrics.csv", timing=False)
    assert read_rows(tmp_path / "killed" / "metrics.csv", timing=False) == whole


def test_a_negative_bonus_is_refused():
    with pytest.raises(ValueError, match=r"count_bonus must be >= 0"):
        DQNConfig(count_bonus=-0.1)
