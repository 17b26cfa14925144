"""Configurations that cannot do what they say are one-line errors; legitimate but odd ones warn."""

import dataclasses

import pytest

from otshare.agents.config import SACConfig
from otshare.config import TrainConfig

ROOMS = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")


def test_no_update_would_happen_is_an_error_naming_both_numbers():
    with pytest.raises(ValueError, match=r"no update would happen: sac's learning_starts \(5000 "
                                         r"random steps first, then an update every 1\) is past "
                                         r"the steps of each task \(2000 = total_steps 4000 // 2 "
                                         r"tasks\)"):
        TrainConfig(tasks=ROOMS, total_steps=4000, sac=SACConfig(learning_starts=5000,
                                                                 buffer_size=100_000))
    # the round updates at agent steps >= learning_starts: one update (at step 2000) is a run
    TrainConfig(tasks=ROOMS, total_steps=4000, sac=SACConfig(learning_starts=2000))
    with pytest.raises(ValueError, match="no update would happen"):
        TrainConfig(tasks=ROOMS, total_steps=4000, sac=SACConfig(learning_starts=2001))
    # and at multiples of update_frequency: steps 1990..2000 hold none of 1500's multiples
    with pytest.raises(ValueError, match=r"then an update every 1500\)"):
        TrainConfig(tasks=ROOMS, total_steps=4000,
                    sac=SACConfig(learning_starts=1990, update_frequency=1500))
    TrainConfig(tasks=ROOMS, total_steps=4000,
                sac=SACConfig(learning_starts=1990, update_frequency=1000))  # at step 2000


def test_a_learner_that_trains_alone_refuses_a_sharing_rule():
    with pytest.raises(ValueError, match="ppo trains each task alone and shares nothing: give "
                                         "--sharing none"):
        TrainConfig(tasks=ROOMS, algo="ppo", sharing="full")
    TrainConfig(tasks=ROOMS, algo="ppo", sharing="none")


def test_a_batch_larger_than_the_buffer_warns():
    config = TrainConfig(tasks=ROOMS, sac=SACConfig(batch_size=5000, buffer_size=500))
    assert config.warnings() == [
        "sac's batch_size (5000) is larger than its buffer_size (500): every batch repeats the "
        "buffer's transitions, at the cost of a full batch; lower --sac.batch-size or raise "
        "--sac.buffer-size"]
    assert TrainConfig(tasks=ROOMS, sac=SACConfig(batch_size=500, buffer_size=500)).warnings() == []


@pytest.mark.parametrize("groups", [("0+",), ("+1",), ("0++1",)])
def test_a_group_with_an_empty_entry_is_an_error(groups):
    with pytest.raises(ValueError, match="has an empty entry"):
        TrainConfig(tasks=ROOMS + ("OTShare/EmptyRoom-TopLeft-v0",), groups=groups)


def test_odd_but_legitimate_settings_warn():
    assert TrainConfig(tasks=ROOMS).warnings() == []
    one = TrainConfig(tasks=ROOMS[:1], sharing="ot", total_steps=1000)
    assert one.warnings() == ["one task and rule 'ot': there is no other task to share with, "
                              "so the run trains alone (as --sharing none)"]
    assert TrainConfig(tasks=ROOMS[:1], sharing="none", total_steps=1000).warnings() == []


def test_a_task_listed_twice_is_refused():
    """Every record file and report keys a task by its label, so two agents of one label would
    mix their rows (the summary, the report's table and figure): the run is refused."""
    with pytest.raises(ValueError, match="'OTShare/Room-Left-v0' is listed more than once"):
        dataclasses.replace(TrainConfig(tasks=ROOMS), tasks=ROOMS + ROOMS[:1])
    kept = TrainConfig(tasks=("CartPole-v1", "CartPole-v1:max_episode_steps=500"))
    assert len(set(s.label for s in kept.task_specs)) == 2


def test_relabel_takes_n_step_targets_of_either_learner():
    """n-step rows keep each summed step's record, so the receiver's reward function can
    recompute their return (otshare.sharing.labels): the n-step learners' runs relabel too."""
    from otshare.agents.config import DQNConfig

    TrainConfig(tasks=ROOMS, algo="dqn", share_reward="relabel", dqn=DQNConfig(n_step=3))
    TrainConfig(tasks=ROOMS, algo="sac", share_reward="relabel", sac=SACConfig(n_step=3))


@pytest.mark.parametrize("episodes", [0, -1])
def test_no_evaluation_episodes_is_refused(episodes):
    """With none, a run would train its whole budget and write NaN evaluations."""
    with pytest.raises(ValueError, match="eval_episodes must be >= 1"):
        TrainConfig(tasks=ROOMS, eval_episodes=episodes)
