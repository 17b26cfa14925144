"""Several environments per task (``num_envs``) and the replay ratio (``update_frequency``,
``gradient_steps``): what each env stores, how many updates a round makes, the envs' seeds,
resume, and the checks on bad settings.

The tasks are scripted (``_scripted_env``): a stored observation says which episode and step of
its env it was made at, so the rows of one env can be followed through the shared buffer.
"""

import dataclasses

import numpy as np
import pytest
from _scripted_env import n_step_row, tasks

from otshare import checks
from otshare.agents.config import DQNConfig, SACConfig, updates_due
from otshare.config import TrainConfig
from otshare.seeds import env_seed
from otshare.train import train
from otshare.train import state as state_module


def _states(config: TrainConfig, out) -> list:
    seen = []
    train(config, out, progress=False,
          on_eval=lambda state, rows: seen.append(dataclasses.replace(state)))
    return seen


def test_each_env_of_a_task_writes_its_own_rows_and_n_step_returns(tmp_path):
    n, envs, rounds, n_step, gamma = 2, 3, 12, 3, 0.9
    # storage only: no update on purpose (a config the checks refuse to users)
    config = checks.unchecked(
        TrainConfig, tasks=tasks(n), sharing="none", seed=1, total_steps=n * envs * rounds,
        eval_every=envs * rounds, eval_episodes=1,
        sac=SACConfig(buffer_size=256, batch_size=4, learning_starts=10**6, n_step=n_step,
                      gamma=gamma, num_envs=envs))
    (state,) = _states(config, tmp_path / "run")
    assert state.agent_step == envs * rounds and state.buffers.size == envs * rounds
    d = state.buffers.data
    for i in range(n):
        for e in range(envs):
            rows = e + envs * np.arange(rounds)  # env e's rows, round after round
            for t, r in enumerate(rows):
                marker, episode, step, _ = d.obs[i, r]
                assert marker == i
                acts = d.action[i, rows[t:t + n_step]]
                m, want, term = n_step_row(episode, step, n_step, rounds - t, acts, gamma)
                assert d.steps[i, r] == m
                assert d.reward[i, r] == pytest.approx(want, rel=1e-6)
                assert d.terminated[i, r] == term
                np.testing.assert_array_equal(d.next_obs[i, r],
                                              [i, episode, step + m, acts[m - 1]])
                if t + 1 < rounds:  # the env's next row continues its own episode
                    _, ep2, step2, _ = d.obs[i, rows[t + 1]]
                    assert (ep2, step2) in {(episode, step + 1), (episode + 1, 0)}


@pytest.mark.parametrize("envs, every, grad, starts, steps, want", [
    (1, 1, 1, 6, 20, 15),  # the thesis's: one update per step from step 6 on
    # rounds (4, 8], (8, 12], ..., (36, 40]: step 8, then 2 multiples of 2 in each round, x 3
    (4, 2, 3, 8, 40, 3 * (1 + 8 * 2)),
    (4, 8, 1, 4, 40, 5),  # replay ratio 1/8: every other round of 4 steps
])
def test_a_round_makes_the_updates_the_replay_ratio_gives(envs, every, grad, starts, steps,
                                                          want, tmp_path):
    config = TrainConfig(tasks=tasks(2), sharing="full", algo="dqn", seed=0,
                         total_steps=2 * steps, eval_every=steps, eval_episodes=1,
                         dqn=DQNConfig(buffer_size=64, batch_size=4, learning_starts=starts,
                                       update_frequency=every, gradient_steps=grad,
                                       num_envs=envs, n_step=1))
    (state,) = _states(config, tmp_path / "run")
    # every update is a self update and a share update (weight 1), each a step of the DQN state
    assert np.asarray(state.learners.step).tolist() == [2 * want, 2 * want]


def test_updates_due_counts_the_multiples_crossed():
    from types import SimpleNamespace

    hp = SimpleNamespace(learning_starts=10, update_frequency=3, gradient_steps=2)
    got = [updates_due(hp, s, s + 4) for s in range(0, 24, 4)]
    # (0,4], (4,8]: before learning; (8,12]: 12 only (9 is before learning_starts 10);
    # (12,16]: 15; (16,20]: 18; (20,24]: 21, 24
    assert got == [0, 0, 2, 2, 2, 4]


def test_every_env_of_a_task_is_reset_with_its_own_seed(tmp_path, monkeypatch):
    seeds = []
    real = state_module.make_task_env

    def recording(spec):
        env = real(spec)
        reset = env.reset

        def spy(*, seed=None, options=None):
            seeds.append(seed)
            return reset(seed=seed, options=options)

        env.reset = spy
        return env

    monkeypatch.setattr(state_module, "make_task_env", recording)
    config = TrainConfig(tasks=tasks(2), sharing="none", seed=5, total_steps=2 * 12,
                         eval_every=12, eval_episodes=1,
                         sac=SACConfig(buffer_size=64, batch_size=4, learning_starts=6,
                                       num_envs=3))
    state_module.init_state(config, None)
    assert seeds == [env_seed(5, i, e) for i in range(2) for e in range(3)]
    assert len(set(seeds)) == 6


def test_a_run_with_several_envs_resumes_to_the_uninterrupted_rows(tmp_path, read_rows,
                                                                   kill_and_resume):
    def rows(path):
        return read_rows(path, timing=False)

    config = TrainConfig(tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"), sharing="full",
                         seed=2, total_steps=2 * 96, eval_every=32, eval_episodes=1,
                         sac=SACConfig(buffer_size=128, batch_size=8, learning_starts=16,
                                       num_envs=4, update_frequency=2))
    train(config, tmp_path / "whole", progress=False)
    kill_and_resume(config, tmp_path / "killed", 64)
    assert rows(tmp_path / "killed" / "metrics.csv") == rows(tmp_path / "whole" / "metrics.csv")
    assert [int(r["agent_step"]) for r in rows(tmp_path / "whole" / "metrics.csv")][::2] == \
        [32, 64, 96]


@pytest.mark.parametrize("change, words", [
    (dict(total_steps=2 * 30), "must be a multiple of sac's num_envs (4)"),
    (dict(eval_every=6), "eval_every (6) must be a multiple"),
])
def test_budgets_that_are_not_whole_rounds_are_refused(change, words):
    base = dict(tasks=tasks(2), sharing="none", total_steps=2 * 32, eval_every=8,
                sac=SACConfig(buffer_size=64, batch_size=4, learning_starts=8, num_envs=4))
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        TrainConfig(**{**base, **change})


def test_a_buffer_smaller_than_one_round_of_n_step_rows_is_refused():
    with pytest.raises(ValueError, match=r"buffer_size \(8\) must be >= n_step \* num_envs"):
        DQNConfig(buffer_size=8, n_step=3, num_envs=4)
