"""What reaches an evaluation: the greedy flag the run asked for, and a fresh seed per episode
(the trainer's evaluation and `otshare evaluate`)."""

import pytest

from otshare import checks
from otshare.agents.config import SACConfig
from otshare.config import TrainConfig
from otshare.seeds import eval_seed

ROOMS = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")


def _config(greedy: bool) -> TrainConfig:
    return checks.unchecked(TrainConfig, tasks=ROOMS, eval_greedy=greedy, eval_episodes=2,
                            total_steps=600, sac=SACConfig(batch_size=16, learning_starts=50))


@pytest.mark.parametrize("greedy", [True, False])
def test_the_trainers_evaluation_acts_as_eval_greedy_says(greedy, monkeypatch):
    from otshare.agents import sac
    from otshare.train import evaluation
    from otshare.train import steps as round_
    from otshare.train.state import init_state

    config = _config(greedy)
    state, _ = init_state(config, None)
    real = round_.replay_steps(sac)
    flags = []

    def act_all(learners, obs, key, flag):
        flags.append(bool(flag))
        return real.act_all(learners, obs, key, flag)

    monkeypatch.setattr(round_, "replay_steps", lambda module: real._replace(act_all=act_all))
    evaluation.evaluate(state.learners, config, episodes=1)
    assert flags and set(flags) == {greedy}


@pytest.mark.slow
def test_otshare_evaluate_plays_one_seeded_episode_each(tmp_path, monkeypatch):
    from otshare.train import playback, train

    run = tmp_path / "run"
    train(TrainConfig(tasks=ROOMS, total_steps=300, eval_every=150, eval_episodes=1, seed=3,
                      sac=SACConfig(batch_size=16, learning_starts=50, buffer_size=300)),
          run, progress=False)
    seeds = []
    real = playback.play_episode

    def spy(env, policy, seed, frames=None):
        seeds.append(seed)
        return real(env, policy, seed, frames)

    monkeypatch.setattr(playback, "play_episode", spy)
    playback.evaluate_run(run, episodes=3)
    assert seeds == [eval_seed(3, i, e) for i in range(2) for e in range(3)]
    assert len(set(seeds)) == 6
