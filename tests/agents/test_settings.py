"""Named learner settings name a learner and its hyper-parameters; applying one sets both."""

import dataclasses

import pytest

from otshare.agents.config import DQNConfig, SACConfig
from otshare.agents.settings import LEARNER_SETTINGS, SAC_SETTINGS, LearnerSetting, sac_setting
from otshare.config import TrainConfig


def test_applying_a_setting_sets_the_learner_and_its_hyper_parameters():
    base = TrainConfig(sharing="full")
    dqn = LEARNER_SETTINGS["dqn"].apply(base)
    assert dqn.algo == "dqn" and dqn.dqn == DQNConfig() and dqn.sharing == "full"
    assert dqn.sac == base.sac  # the other learners' fields untouched
    nstep = LEARNER_SETTINGS["minigrid-nstep"].apply(base)
    assert nstep.algo == "sac" and nstep.sac.n_step == 5 and nstep.sac.learning_starts == 5000
    stock = LEARNER_SETTINGS["minigrid-dqn"].apply(base)
    assert stock.algo == "dqn" and stock.dqn.encoder == "conv" and stock.dqn.num_envs == 8
    assert stock.num_envs == 8 and base.num_envs == 1
    gap = LEARNER_SETTINGS["minigrid-al"].apply(base)  # minigrid-dqn plus advantage learning
    assert gap.dqn == dataclasses.replace(stock.dqn, advantage_learning=0.9)
    assert stock.dqn.advantage_learning == 0.0


def test_a_setting_of_a_learner_that_trains_alone_shares_nothing():
    from otshare.agents.config import PPOConfig

    ppo = LearnerSetting("ppo", PPOConfig(num_steps=64)).apply(TrainConfig(sharing="ot"))
    assert ppo.algo == "ppo" and ppo.sharing == "none" and ppo.ppo.num_steps == 64


def test_the_sac_view_keeps_the_sac_settings_only():
    assert set(SAC_SETTINGS) == {"thesis", "sac-stable", "minigrid-nstep"}
    assert sac_setting("thesis") == SACConfig()
    with pytest.raises(ValueError, match="'dqn' is a dqn setting, not a SAC one"):
        sac_setting("dqn")


def test_a_runs_header_tells_minigrid_al_from_minigrid_dqn():
    from otshare.agents.registry import get_learner

    describe = get_learner("dqn").describe
    al, plain = LEARNER_SETTINGS["minigrid-al"].hp, LEARNER_SETTINGS["minigrid-dqn"].hp
    assert "advantage learning 0.9" in describe(al)
    assert "advantage" not in describe(plain) and describe(plain).startswith("DQN (double dueling")


def test_a_runs_header_tells_sac_stable_from_thesis():
    from otshare.agents.registry import get_learner

    describe = get_learner("sac").describe
    stable, thesis = LEARNER_SETTINGS["sac-stable"].hp, LEARNER_SETTINGS["thesis"].hp
    assert "no entropy bonus in the target" in describe(stable)
    assert "entropy" not in describe(thesis) and describe(thesis).startswith("SAC (n-step 1,")


def test_the_minigrid_settings_hold_their_documented_values():
    """Every field that makes minigrid-dqn what docs/agents.md describes (a conv DQN, 8 envs, an
    update every 4th step, 5000 random steps, epsilon over 15k updates); minigrid-al adds
    advantage learning 0.9 and nothing else; both evaluate greedily."""
    want = DQNConfig(encoder="conv", num_envs=8, update_frequency=4, learning_starts=5_000,
                     exploration_updates=15_000)
    assert LEARNER_SETTINGS["minigrid-dqn"].hp == want
    assert LEARNER_SETTINGS["minigrid-al"].hp == dataclasses.replace(want, advantage_learning=0.9)
    assert LEARNER_SETTINGS["minigrid-dqn"].eval_greedy and LEARNER_SETTINGS["minigrid-al"].eval_greedy
