"""Reward labels of shared transitions, and the rooms' reward functions that relabel."""

import numpy as np
import pytest
from minigrid.core.constants import COLOR_TO_IDX

from otshare.config import parse_task
from otshare.envs import make_env
from otshare.sharing.labels import Relabel, label_shared, record_info, relabel_spec


def _room(task: str):
    s = parse_task(task)
    return make_env(s.env_id, **dict(s.kwargs))


def _reward_for(env):
    return env.get_wrapper_attr("reward_for")


def test_source_and_zero_labels():
    r = np.array([[0.5, 0.0], [1.0, 0.2]])
    d = np.array([[1.0, 0.0], [0.0, 1.0]])
    info = np.zeros((2, 2, 0), np.float32)
    got_r, got_d = label_shared("source", r, d, info, np.array([0, 1]))
    np.testing.assert_array_equal(got_r, r)
    np.testing.assert_array_equal(got_d, d)
    got_r, got_d = label_shared("zero", r, d, info, np.array([0, 1]))
    np.testing.assert_array_equal(got_r, 0.0)
    np.testing.assert_array_equal(got_d, d)  # UDS keeps the termination
    with pytest.raises(ValueError, match="share_reward must be one of"):
        label_shared("half", r, d, info, np.array([0, 1]))


def test_relabel_calls_each_receivers_reward_function_on_its_rows():
    fns = (lambda info: (info["t"] * 0 + 1.0, info["t"] == 1),
           lambda info: (info["t"] * 2.0, info["t"] == 3))
    relabel = Relabel(("t",), (1,), fns)
    info = np.array([[[1.0], [3.0]], [[1.0], [3.0]], [[2.0], [1.0]]], np.float32)
    r, d = label_shared("relabel", np.zeros((3, 2)), np.zeros((3, 2)), info,
                        np.array([0, 1, 1]), relabel)
    np.testing.assert_array_equal(r, [[1, 1], [2, 6], [4, 2]])
    np.testing.assert_array_equal(d, [[1, 0], [0, 1], [0, 0]])


def test_multicolor_relabel_by_hand():
    red = _room("OTShare/MultiColorRoom-v0:n_goals=2,target_color=red")
    green = _room("OTShare/MultiColorRoom-v0:n_goals=2,target_color=green")
    # steps of some room: onto the red goal at step 20, onto the green goal at step 50, on no
    # goal, and a turn while standing on the red goal (moved 0) at step 21
    info = {"agent_pos": np.array([[2, 3], [4, 4], [1, 1], [2, 3]]),
            "step_count": np.array([20, 50, 7, 21]),
            "goal_color": np.array([COLOR_TO_IDX["red"], COLOR_TO_IDX["green"], -1,
                                    COLOR_TO_IDX["red"]]),
            "moved": np.array([1, 1, 1, 0])}
    r, d = _reward_for(red)(info)
    np.testing.assert_allclose(r, [1 - 0.9 * 20 / 200, 0, 0, 0], rtol=1e-6)
    np.testing.assert_array_equal(d, [1, 0, 0, 0])
    r, d = _reward_for(green)(info)
    np.testing.assert_allclose(r, [0, 1 - 0.9 * 50 / 200, 0, 0], rtol=1e-6)
    np.testing.assert_array_equal(d, [0, 1, 0, 0])


def test_trap_room_relabel_ends_on_any_goal_and_rewards_only_the_target():
    red = _room("OTShare/MultiColorRoom-v0:n_goals=2,target_color=red,wrong_goal_ends=True")
    info = {"agent_pos": np.array([[2, 3], [4, 4], [1, 1], [4, 4]]),
            "step_count": np.array([20, 50, 7, 51]),
            "goal_color": np.array([COLOR_TO_IDX["red"], COLOR_TO_IDX["green"], -1,
                                    COLOR_TO_IDX["green"]]),
            "moved": np.array([1, 1, 1, 0])}
    r, d = _reward_for(red)(info)
    np.testing.assert_allclose(r, [1 - 0.9 * 20 / 200, 0, 0, 0], rtol=1e-6)
    np.testing.assert_array_equal(d, [1, 1, 0, 0])


def test_goal_room_relabel_by_hand():
    left, right = _room("OTShare/Room-Left-v0"), _room("OTShare/Room-Right-v0")
    # the left room's goal cell (1, 3) and the right room's (5, 3), 7x7 rooms, max_steps 196;
    # the last step turns on the right room's goal cell (in the left room, where it is empty)
    info = {"agent_pos": np.array([[1, 3], [5, 3], [3, 3], [5, 3]]),
            "step_count": np.array([10, 98, 5, 99]),
            "goal_color": np.array([COLOR_TO_IDX["green"], -1, -1, -1]),
            "moved": np.array([1, 1, 1, 0])}
    r, d = _reward_for(left)(info)
    np.testing.assert_allclose(r, [1 - 0.9 * 10 / 196, 0, 0, 0], rtol=1e-6)
    np.testing.assert_array_equal(d, [1, 0, 0, 0])
    r, d = _reward_for(right)(info)
    np.testing.assert_allclose(r, [0, 1 - 0.9 * 98 / 196, 0, 0], rtol=1e-6)
    np.testing.assert_array_equal(d, [0, 1, 0, 0])


def test_a_turn_on_another_rooms_goal_is_not_its_goal_step():
    # in the red-target room the agent walks onto the green goal (no end there) and turns on
    # it: for the green-target room only the step onto the goal is a goal step
    red = _room("OTShare/MultiColorRoom-v0:n_goals=2,target_color=red")
    green = _room("OTShare/MultiColorRoom-v0:n_goals=2,target_color=green")
    red.reset(seed=3)
    base = red.unwrapped
    goal = next((x, y) for x in range(base.width) for y in range(base.height)
                if (c := base.grid.get(x, y)) is not None and c.type == "goal"
                and c.color == "green")
    for d, (dx, dy) in enumerate([(1, 0), (0, 1), (-1, 0), (0, -1)]):  # MiniGrid's headings
        start = (goal[0] - dx, goal[1] - dy)
        if base.grid.get(*start) is None:
            base.agent_pos, base.agent_dir = start, d
            break
    steps = [red.step(a) for a in (2, 0, 1)]  # forward onto the goal, then turn left, right
    assert [s[2] for s in steps] == [False] * 3  # the red room goes on
    infos = [s[4] for s in steps]
    assert [i["goal_color"] for i in infos] == [COLOR_TO_IDX["green"]] * 3
    assert [i["moved"] for i in infos] == [1, 0, 0]
    batch = {k: np.array([i[k] for i in infos]) for k in ("agent_pos", "step_count",
                                                          "goal_color", "moved")}
    r, d = _reward_for(green)(batch)
    assert r[0] > 0 and list(r[1:]) == [0, 0]
    np.testing.assert_array_equal(d, [1, 0, 0])


@pytest.mark.parametrize("task", ["OTShare/Room-Left-v0", "OTShare/EmptyRoom-BottomRight-v0",
                                  "OTShare/MultiColorRoom-v0:n_goals=3,target_color=blue",
                                  "OTShare/MultiColorRoom-v0:n_goals=2,size=6,max_steps=60"])
def test_a_rooms_reward_function_gives_its_own_rewards_back(task):
    env = _room(task)
    keys = env.get_wrapper_attr("relabel_keys")
    relabel = relabel_spec([env], [task], [env.reset(seed=0)[1]])
    rng = np.random.default_rng(1)
    records, rewards, terms = [], [], []
    for _ in range(3000):
        _, r, term, trunc, info = env.step(int(rng.integers(3)))
        records.append(record_info(info, relabel))
        rewards.append(r)
        terms.append(term)
        if term or trunc:
            env.reset()
    assert sum(terms) >= 3 and relabel.keys == keys
    got_r, got_d = label_shared("relabel", np.zeros((1, 3000)), np.zeros((1, 3000)),
                                np.array(records)[None], np.array([0]), relabel)
    np.testing.assert_allclose(got_r[0], rewards, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(got_d[0], np.array(terms, np.float32))


def test_relabel_needs_a_reward_function_and_common_fields():
    stock = make_env("MiniGrid-Empty-5x5-v0")
    with pytest.raises(ValueError, match="'MiniGrid-Empty-5x5-v0' has no reward function"):
        relabel_spec([stock], ["MiniGrid-Empty-5x5-v0"], [stock.reset(seed=0)[1]])
    room = _room("OTShare/Room-Left-v0")
    info = room.reset(seed=0)[1]
    spec = relabel_spec([room, room], ["a", "b"], [info, info])
    assert spec.width == 5  # agent_pos (2), step_count, goal_color, moved
    with pytest.raises(ValueError, match="does not hold"):
        relabel_spec([room], ["a"], [{"agent_pos": (1, 1)}])


def test_relabel_refuses_the_same_keys_with_different_sizes():
    # the buffer stores every task's record in one layout: a task whose agent_pos has 3 numbers
    # cannot be unpacked with another's of 2
    room = _room("OTShare/Room-Left-v0")
    info = room.reset(seed=0)[1]
    wide = {**info, "agent_pos": (1, 2, 3)}
    with pytest.raises(ValueError, match="record different relabel fields"):
        relabel_spec([room, room], ["a", "b"], [info, wide])


def test_multicolor_relabel_uses_the_rooms_own_horizon():
    # MiniGrid's reward 1 - 0.9 * step_count / max_steps with this room's max_steps (50), not
    # the default horizon (200)
    red = _room("OTShare/MultiColorRoom-v0:n_goals=2,target_color=red,max_steps=50")
    info = {"agent_pos": np.array([[2, 3], [2, 3]]), "step_count": np.array([20, 45]),
            "goal_color": np.array([COLOR_TO_IDX["red"]] * 2), "moved": np.array([1, 1])}
    r, d = _reward_for(red)(info)
    np.testing.assert_allclose(r, [1 - 0.9 * 20 / 50, 1 - 0.9 * 45 / 50], rtol=1e-6)
    np.testing.assert_array_equal(d, [1, 1])


# --------------------------------------------------------------------------- n-step rows
def _record_fn(rewards: dict, ends: dict):
    """A reward function over records holding a step id ``k``: reward ``rewards[k]``,
    terminal iff ``k in ends``."""
    def fn(info):
        k = np.asarray(info["k"]).astype(int)
        return (np.vectorize(lambda v: rewards.get(v, 0.0))(k).astype(np.float32),
                np.isin(k, list(ends)).astype(np.float32))
    return fn


def test_n_step_rows_are_relabelled_step_by_step_and_cut_at_the_receivers_end():
    # three rows of 3 slots; the receiver rewards steps 1..9 with k / 10 and ends on step 5
    fn = _record_fn({k: k / 10 for k in range(1, 10)}, ends={5})
    relabel = Relabel(("k",), (1,), (fn,))
    g = 0.5
    info = np.array([[[1, 2, 3], [4, 5, 6], [7, 8, 0]]], np.float32)  # slot j: step j's record
    steps = np.array([[3, 3, 2]])  # the last row holds 2 steps (cut where its source's ended)
    r, d = label_shared("relabel", np.zeros((1, 3)), np.zeros((1, 3)), info, np.array([0]),
                        relabel, steps, g)
    np.testing.assert_allclose(r[0], [0.1 + g * 0.2 + g * g * 0.3,  # three steps, no end
                                      0.4 + g * 0.5,  # ends at its second step: the third cut
                                      0.7 + g * 0.8],  # slot 2 is past its steps: not read
                               rtol=1e-6)
    np.testing.assert_array_equal(d[0], [0, 1, 0])
    with pytest.raises(ValueError, match="need their steps and discount"):
        label_shared("relabel", np.zeros((1, 3)), np.zeros((1, 3)), info, np.array([0]),
                     relabel)


@pytest.mark.parametrize("task", ["OTShare/Room-Left-v0",
                                  "OTShare/MultiColorRoom-v0:n_goals=3,target_color=blue",
                                  "OTShare/MultiColorRoom-v0:n_goals=2,wrong_goal_ends=True"])
def test_a_rooms_reward_function_gives_its_own_n_step_returns_back(task):
    # the buffer keeps each summed step's record in its slot; the task's own reward function on
    # them must give the stored return and termination back, bit for bit
    from otshare.train.buffer import Transitions, add, init_buffers

    n_step, gamma, steps = 3, 0.99, 3000
    env = _room(task)
    relabel = relabel_spec([env], [task], [env.reset(seed=0)[1]])
    buf = init_buffers(1, steps, (1,), np.float32, info_width=n_step * relabel.width)
    rng = np.random.default_rng(2)
    for _ in range(steps):
        _, r, term, trunc, info = env.step(int(rng.integers(3)))
        step = Transitions(obs=np.zeros((1, 1), np.float32), action=np.zeros(1, np.int32),
                           reward=np.array([r], np.float32), next_obs=np.zeros((1, 1), np.float32),
                           terminated=np.array([term], np.float32),
                           position=np.zeros((1, 2), np.float32),
                           info=record_info(info, relabel)[None])
        buf = add(buf, step, np.array([term or trunc]), n_step, gamma)
        if term or trunc:
            env.reset()
    d = buf.data
    assert d.terminated.sum() >= 3 and set(np.unique(d.steps)) == {1, 2, 3}
    assert (d.reward > 0).sum() >= 3 * 2  # rewarded steps, each summed into several rows
    got_r, got_d = label_shared("relabel", d.reward, d.terminated, d.info, np.array([0]),
                                relabel, d.steps, gamma)
    np.testing.assert_array_equal(got_r, d.reward)
    np.testing.assert_array_equal(got_d, d.terminated)
