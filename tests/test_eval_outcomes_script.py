"""scripts/eval_outcomes.py: how an evaluation episode ends, on a MiniGrid room played by hand."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from otshare.envs import make_env

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("eval_outcomes", ROOT / "scripts" / "eval_outcomes.py")
eval_outcomes = importlib.util.module_from_spec(spec)
spec.loader.exec_module(eval_outcomes)


def test_a_policy_that_repeats_done_times_out_and_one_that_walks_to_the_goal_succeeds():
    env = make_env("MiniGrid-Empty-5x5-v0")  # agent at (1, 1) facing east, goal at (3, 3)
    rng = np.random.default_rng(0)
    total, truncated, actions = eval_outcomes.play(lambda obs: 6, env, 0, 0.0, rng)
    assert (total, truncated) == (0.0, True)
    assert eval_outcomes.outcome(total, truncated) == "time-out"
    assert len(actions) == env.unwrapped.max_steps and set(actions) == {6}

    route = iter([2, 2, 1, 2, 2])  # forward, forward, turn right, forward, forward
    total, truncated, actions = eval_outcomes.play(lambda obs: next(route), env, 0, 0.0, rng)
    assert eval_outcomes.outcome(total, truncated) == "success" and actions == [2, 2, 1, 2, 2]
    assert total == pytest.approx(1 - 0.9 * 5 / env.unwrapped.max_steps)


def test_epsilon_one_plays_uniformly_random_actions():
    env = make_env("MiniGrid-Empty-5x5-v0")
    _, _, actions = eval_outcomes.play(lambda obs: 6, env, 0, 1.0, np.random.default_rng(1))
    assert set(actions) - {6}  # the policy's action alone would be all 6s


def test_a_folder_that_is_not_a_run_is_refused_with_exit_code_2(tmp_path, capsys):
    assert eval_outcomes.main([str(tmp_path)]) == 2
    assert "is not a run directory" in capsys.readouterr().err


def test_an_attribute_of_the_episode_end_is_read_from_the_unwrapped_env():
    env = make_env("MiniGrid-RedBlueDoors-6x6-v0")
    env.reset(seed=0)
    assert eval_outcomes.attribute(env, "red_door.is_open") is False
    env.unwrapped.red_door.is_open = True
    assert eval_outcomes.attribute(env, "red_door.is_open") is True
    with pytest.raises(ValueError, match="'green_door' is missing"):
        eval_outcomes.attribute(env, "green_door.is_open")
