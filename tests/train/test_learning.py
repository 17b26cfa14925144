"""Both learners solve a corner room through the trainer, within a small budget (seeded)."""

import pytest

from otshare.agents.ppo import PPOConfig
from otshare.config import TrainConfig
from otshare.envs.visitation import state_visitation
from otshare.train import load_policy, train
from otshare.train.tasks import make_task_env
from otshare.config import parse_task

pytestmark = pytest.mark.slow  # each test trains a run of its own

TASK = "OTShare/EmptyRoom-TopLeft-v0"


def test_sac_solves_a_corner_room(tmp_path, read_rows):
    cfg = TrainConfig(tasks=(TASK,), sharing="none", total_steps=3000, eval_every=1000,
                      eval_episodes=10, eval_greedy=True, seed=0)
    train(cfg, tmp_path / "sac", progress=False)
    final = read_rows(tmp_path / "sac" / "metrics.csv")[-1]
    assert float(final["eval_success"]) == 1.0
    # 7x7 room, start (3,3) facing up, goal (1,1): 2 forward, turn, 2 forward = 5 steps;
    # MiniGrid's reward 1 - 0.9 * 5/196 = 0.977. Allow a detour of a few steps.
    assert float(final["eval_return"]) > 0.93


def test_ppo_solves_a_corner_room_and_its_policy_visits_the_corner(tmp_path, read_rows):
    cfg = TrainConfig(tasks=(TASK,), algo="ppo", sharing="none", total_steps=12_000,
                      eval_episodes=10, eval_greedy=True, seed=0, ppo=PPOConfig())
    out = train(cfg, tmp_path / "ppo", progress=False)
    final = read_rows(out / "metrics.csv")[-1]
    assert float(final["eval_success"]) == 1.0 and float(final["eval_return"]) > 0.93
    vis = state_visitation(make_task_env(parse_task(TASK)), load_policy(out, 0, greedy=True),
                           episodes=5, seed=0)
    # The greedy path runs up the column x=3 and along the row y=1 to the goal at (1, 1).
    assert vis.probs[1, 1] > 0.1 and vis.probs[5, 5] == 0.0
