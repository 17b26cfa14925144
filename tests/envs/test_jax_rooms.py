"""The JAX rooms against the MiniGrid rooms they mirror: from the same room, every step of many
random action sequences gives the same view, reward, termination, truncation and agent cell."""

import gymnasium as gym
import jax
import numpy as np
import pytest

import otshare.envs  # noqa: F401  (registers the OTShare ids)
from otshare.envs import TASKS
from otshare.envs.jax_rooms import make_jax_room, reset, step

ROOMS = [env_id for env_id, (entry, _) in TASKS.items() if entry.endswith(":make_room")]
VARIANTS = [{}, {"size": 9}, {"size": 5, "max_steps": 12}, {"agent_start_dir": 0},
            {"agent_start_pos": (1, 2)}]


def _episodes(env_id, kwargs, n_seqs, length, seed):
    """Run ``n_seqs`` random action sequences in both rooms (the MiniGrid one reset after each
    episode end, as the JAX one is) and compare every step."""
    goal = TASKS[env_id][1]["goal"]
    env = gym.make(env_id, **kwargs)
    room = make_jax_room(goal, **kwargs)
    jstep = jax.jit(lambda s, a: step(room, s, a))
    rng = np.random.default_rng(seed)
    ends = 0
    for _ in range(n_seqs):
        obs, info = env.reset(seed=int(rng.integers(2**31)))
        state, jobs = reset(room)
        np.testing.assert_array_equal(np.asarray(jobs), obs)
        assert tuple(np.asarray(state.pos)) == tuple(info["agent_pos"])
        for t in range(length):
            a = int(rng.integers(3))
            obs, r, term, trunc, info = env.step(a)
            state, jobs, jr, jterm, jtrunc = jstep(state, a)
            where = (env_id, kwargs, t, a)
            np.testing.assert_array_equal(np.asarray(jobs), obs, err_msg=str(where))
            assert np.float32(r) == np.asarray(jr), where
            assert (bool(term), bool(trunc)) == (bool(jterm), bool(jtrunc)), where
            assert tuple(np.asarray(state.pos)) == tuple(info["agent_pos"]), where
            assert int(state.dir) == info["agent_dir"], where
            if term or trunc:
                ends += 1
                break
    env.close()
    return ends


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ROOMS)
def test_every_step_of_random_actions_agrees_with_the_minigrid_room(env_id):
    ends = _episodes(env_id, {}, n_seqs=20, length=250, seed=0)
    assert ends == 20  # every sequence ran to an episode end: goals and truncations were met


@pytest.mark.slow
@pytest.mark.parametrize("kwargs", VARIANTS)
def test_the_room_options_agree_too(kwargs):
    for env_id in ("OTShare/EmptyRoom-TopRight-v0", "OTShare/Room-Left-v0"):
        _episodes(env_id, kwargs, n_seqs=6, length=250, seed=1)


def test_a_goal_reached_is_rewarded_and_ends_the_episode_as_in_minigrid():
    # top-left from the centre facing up: forward twice, left, forward twice reaches (1, 1)
    room = make_jax_room("top_left")
    state, _ = reset(room)
    for a in (2, 2, 0, 2):
        state, _, r, term, _ = step(room, state, a)
        assert not term and r == 0
    state, _, r, term, trunc = step(room, state, 2)
    assert term and not trunc and tuple(np.asarray(state.pos)) == (1, 1)
    assert r == np.float32(1 - 0.9 * (5 / room.max_steps))


def test_a_batch_of_rooms_steps_under_vmap():
    room = make_jax_room("bottom_right")
    state, _ = reset(room)
    states = jax.tree.map(lambda x: np.stack([x] * 4), state)
    actions = np.array([0, 1, 2, 2])
    out = jax.vmap(lambda s, a: step(room, s, a))(states, actions)
    for i, a in enumerate(actions):
        one = step(room, state, int(a))
        for got, want in zip(jax.tree.leaves(out), jax.tree.leaves(one)):
            np.testing.assert_array_equal(np.asarray(got)[i], np.asarray(want))
