"""The multi-colour room: only the target colour ends the episode, random layouts, validation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import otshare.envs  # noqa: F401  (registers the ids)
from otshare.envs.multicolor import GOAL_COLORS, goal_colors, min_size, multicolor_tasks

ID = "OTShare/MultiColorRoom-v0"


def goals_of(base) -> dict[str, tuple[int, int]]:
    return {
        base.grid.get(x, y).color: (x, y)
        for x in range(base.width)
        for y in range(base.height)
        if base.grid.get(x, y) is not None and base.grid.get(x, y).type == "goal"
    }


def walk(env, actions):
    out = None
    for action in actions:
        out = env.step(action)
        assert not out[2], "episode ended before the end of the plan"
    return out


@pytest.mark.parametrize("seed", range(5))
def test_target_goal_terminates_with_minigrid_reward(seed, plan):
    env = gym.make(ID, n_goals=4, target_color="blue")
    env.reset(seed=seed)
    base = env.unwrapped
    target = goals_of(base)["blue"]
    actions = plan(base, target)
    walk(env, actions[:-1])
    _, reward, terminated, truncated, info = env.step(actions[-1])
    assert terminated and not truncated and info["agent_pos"] == target
    assert reward == pytest.approx(1 - 0.9 * len(actions) / 200, abs=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_with_wrong_goal_ends_a_wrong_colour_goal_ends_the_episode_unrewarded(seed, plan):
    env = gym.make(ID, n_goals=2, target_color="red", wrong_goal_ends=True)
    env.reset(seed=seed)
    base = env.unwrapped
    goals = goals_of(base)
    actions = plan(base, goals["green"], avoid={goals["red"]})
    walk(env, actions[:-1])
    _, reward, terminated, truncated, info = env.step(actions[-1])
    assert terminated and not truncated and reward == 0 and info["agent_pos"] == goals["green"]
    env.reset(seed=seed)
    actions = plan(base, goals["red"], avoid={goals["green"]})
    walk(env, actions[:-1])
    _, reward, terminated, _, _ = env.step(actions[-1])
    assert terminated and reward == pytest.approx(1 - 0.9 * len(actions) / 200, abs=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_wrong_colour_goal_is_walkable_and_gives_nothing(seed, plan):
    env = gym.make(ID, n_goals=3, target_color="red")
    env.reset(seed=seed)
    base = env.unwrapped
    goals = goals_of(base)
    for color in ("green", "blue"):
        actions = plan(base, goals[color], avoid={goals["red"]})
        for action in actions:
            _, reward, terminated, truncated, info = env.step(action)
            assert reward == 0 and not terminated
        assert info["agent_pos"] == goals[color]
    assert goals_of(base) == goals  # the goals stay where they are
    actions = plan(base, goals["red"])
    walk(env, actions[:-1])
    assert env.step(actions[-1])[2]


def test_truncation_at_default_horizon_200():
    env = gym.make(ID)
    env.reset(seed=0)
    assert env.unwrapped.max_steps == 200
    for t in range(1, 201):
        _, reward, terminated, truncated, _ = env.step(0)  # turning never reaches a goal
        assert reward == 0 and not terminated and truncated == (t == 200)


def test_start_and_goals_are_random_each_episode():
    env = gym.make(ID, n_goals=6)
    layouts, starts = set(), set()
    for seed in range(20):
        _, info = env.reset(seed=seed)
        starts.add((info["agent_pos"], info["agent_dir"]))
        layouts.add(tuple(sorted(goals_of(env.unwrapped).items())))
        assert info["agent_pos"] not in goals_of(env.unwrapped).values()
    assert len(starts) > 10 and len(layouts) == 20
    assert len({d for _, d in starts}) == 4


@pytest.mark.parametrize("n_goals", range(2, 7))
def test_n_goals_distinct_colours(n_goals):
    env = gym.make(ID, n_goals=n_goals, target_color="red")
    env.reset(seed=n_goals)
    assert sorted(goals_of(env.unwrapped)) == sorted(goal_colors(n_goals))
    assert env.unwrapped.mission == "get to the red goal square"


def test_smallest_room_holds_six_goals():
    env = gym.make(ID, n_goals=6, size=min_size(6))
    for seed in range(5):
        env.reset(seed=seed)
        assert len(goals_of(env.unwrapped)) == 6


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_goals": 7}, r"n_goals=7 .*from 2 to 6"),
        ({"n_goals": 1}, r"n_goals=1 .*from 2 to 6"),
        ({"target_color": "pink"}, r"target_color='pink'.*allowed: 'red', 'green'.*MiniGrid's colours"),
        ({"n_goals": 2, "target_color": "grey"}, r"target_color='grey'.*n_goals=2.*'red', 'green'"),
        ({"n_goals": 6, "size": 4}, r"size=4 is too small for n_goals=6.*>= 5"),
        ({"max_steps": -1}, r"max_steps=-1"),
    ],
)
def test_invalid_multicolor_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ID, **kwargs)


def test_multicolor_tasks_one_target_colour_each():
    tasks = multicolor_tasks(4, size=9)
    assert [t.kwargs["target_color"] for t in tasks] == list(GOAL_COLORS[:4])
    assert all(t.env_id == ID and t.kwargs["n_goals"] == 4 and t.kwargs["size"] == 9 for t in tasks)
    env = tasks[2].make()
    env.reset(seed=0)
    assert env.unwrapped.target_color == "blue" and env.unwrapped.width == 9
    assert [t.kwargs["n_goals"] for t in multicolor_tasks(1)] == [2]
    assert len(multicolor_tasks(2, n_goals=6)) == 2


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((7,), {}, r"n_goals=7"),
        ((3,), {"n_goals": 2}, r"k=3 .*from 1 to n_goals=2"),
        ((2,), {"target_color": "red"}, r"target_color is set per task"),
        ((6,), {"size": 4}, r"size=4 is too small"),
    ],
)
def test_multicolor_tasks_invalid(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        multicolor_tasks(*args, **kwargs)


def test_observation_distinguishes_goal_colours():
    env = gym.make(ID, n_goals=6, obs="full")
    obs, _ = env.reset(seed=3)
    goal_cells = obs[obs[..., 0] == 8]  # MiniGrid's object index for "goal"
    assert sorted(goal_cells[:, 1].tolist()) == list(range(6))  # colour indices 0..5
    assert obs.dtype == np.uint8
