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


def _same_step(env, jstep, state, action, where):
    """Step both rooms with ``action``; assert they agree (view, float32 reward, termination,
    truncation, cell, heading); the JAX room's new state and MiniGrid's reward, ends."""
    obs, r, term, trunc, info = env.step(action)
    state, jobs, jr, jterm, jtrunc = jstep(state, action)
    np.testing.assert_array_equal(np.asarray(jobs), obs, err_msg=str(where))
    assert np.float32(r) == np.asarray(jr), where
    assert (bool(term), bool(trunc)) == (bool(jterm), bool(jtrunc)), where
    assert tuple(np.asarray(state.pos)) == tuple(info["agent_pos"]), where
    assert int(state.dir) == info["agent_dir"], where
    return state, r, term, trunc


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
            state, r, term, trunc = _same_step(env, jstep, state, a, (env_id, kwargs, t, a))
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


# --------------------------------------------------------------------------- the multi-colour room
MULTICOLOR = [{}, {"n_goals": 4, "target_color": "blue"}, {"n_goals": 6, "size": 9},
              {"n_goals": 3, "wrong_goal_ends": True, "max_steps": 60}]


def _layout_of(env):
    """The MiniGrid room's layout after a reset, as a RoomState: goals in the room's colour order."""
    from minigrid.core.constants import COLOR_TO_IDX

    u = env.unwrapped
    cells = {}
    for x in range(u.width):
        for y in range(u.height):
            cell = u.grid.get(x, y)
            if cell is not None and cell.type == "goal":
                cells[COLOR_TO_IDX[cell.color]] = (x, y)
    return cells, tuple(u.agent_pos), int(u.agent_dir)


@pytest.mark.slow
@pytest.mark.parametrize("kwargs", MULTICOLOR)
def test_every_step_from_the_same_layout_agrees_with_the_minigrid_multicolour_room(kwargs):
    from otshare.envs.jax_rooms import RoomState, make_jax_multicolor, observe

    env = gym.make("OTShare/MultiColorRoom-v0", **kwargs)
    room = make_jax_multicolor(**kwargs)
    jstep = jax.jit(lambda s, a: step(room, s, a))
    rng = np.random.default_rng(2)
    outcomes = set()
    for episode in range(25):
        obs, _ = env.reset(seed=episode)
        cells, pos, heading = _layout_of(env)
        goals = np.array([cells[int(c)] for c in np.asarray(room.colors)], np.int32)
        state = RoomState(np.array(pos, np.int32), np.int32(heading), np.int32(0), goals)
        np.testing.assert_array_equal(np.asarray(observe(room, state)), obs)
        for t in range(room.max_steps):
            a = int(rng.integers(3))
            state, r, term, trunc = _same_step(env, jstep, state, a, (kwargs, episode, t, a))
            if term or trunc:
                outcomes.add("rewarded" if r > 0 else "ended" if term else "truncated")
                break
    env.close()
    assert "rewarded" in outcomes and len(outcomes) >= 2  # the target and another end were met


def test_the_multicolour_start_distribution_is_the_minigrid_room_s():
    # agent cell, heading and each goal's cell over 3000 resets of each: a chi-square test of
    # homogeneity per marginal; and the layout's invariants on every JAX reset
    from scipy.stats import chi2_contingency

    from otshare.envs.jax_rooms import make_jax_multicolor

    n, kwargs = 3000, {"n_goals": 3}
    env = gym.make("OTShare/MultiColorRoom-v0", **kwargs)
    room = make_jax_multicolor(**kwargs)
    states, _ = jax.vmap(lambda k: reset(room, k))(jax.random.split(jax.random.key(0), n))
    pos, heading, goals = (np.asarray(x) for x in (states.pos, states.dir, states.goals))
    assert ((goals >= 1) & (goals <= 6)).all() and ((pos >= 1) & (pos <= 6)).all()
    assert not (goals == pos[:, None]).all(-1).any()  # the agent never starts on a goal
    assert all(len({tuple(g) for g in layout}) == 3 for layout in goals)  # distinct cells
    mg = []
    for seed in range(10_000, 10_000 + n):
        env.reset(seed=seed)
        mg.append(_layout_of(env))
    colors = np.asarray(room.colors)
    marginals = {
        "agent cell": (pos[:, 0] * 10 + pos[:, 1], [p[0] * 10 + p[1] for _, p, _ in mg]),
        "heading": (heading, [d for _, _, d in mg]),
        **{f"goal {g}": (goals[:, g, 0] * 10 + goals[:, g, 1],
                         [c[int(colors[g])][0] * 10 + c[int(colors[g])][1] for c, _, _ in mg])
           for g in range(3)},
    }
    for name, (jax_values, mg_values) in marginals.items():
        keys = sorted(set(jax_values.tolist()) | set(mg_values))
        table = [[int(np.sum(jax_values == k)) for k in keys], [mg_values.count(k) for k in keys]]
        assert chi2_contingency(table).pvalue > 1e-3, name
