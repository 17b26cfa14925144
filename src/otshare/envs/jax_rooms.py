"""The corner and left/right rooms (:mod:`otshare.envs.rooms`) as pure JAX functions.

``reset(room)`` and ``step(room, state, action)`` give what the MiniGrid room gives through
otshare's wrappers: the 7x7x3 egocentric view (MiniGrid's ``(object, colour, state)`` encoding,
indexed ``[x, y]``), the reward ``1 - 0.9 * step_count / max_steps`` on reaching the goal, the
termination on the goal and the truncation at ``max_steps``, and the agent's cell. They are
jittable and ``vmap``-able (a batch of rooms is a batch of states), so an episode can run inside
a compiled program. The MiniGrid rooms stay the reference (rendering, heatmaps, relabelling):
``tests/envs/test_jax_rooms.py`` checks every step of random action sequences against them.

Written here rather than taken from navix or xland-minigrid: the rooms are an empty walled
square with one goal and a fixed start, so their whole dynamics is a few array operations
(MiniGrid's ``gen_obs`` with ``see_through_walls=True``, its forward, left and right actions),
and neither library has these rooms with otshare's start, headings and reward; their general
grid machinery (entities, rules, occlusion) would be the larger part to check.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from otshare.envs.rooms import DEFAULT_SIZE, UP, check_room_args, default_start, goal_cell

__all__ = ["JaxRoom", "RoomState", "make_jax_room", "observe", "reset", "step"]

VIEW = 7
"""MiniGrid's default ``agent_view_size``: the side of the egocentric view."""
EMPTY, WALL, GOAL = (1, 0, 0), (2, 5, 0), (8, 1, 0)
"""MiniGrid's encodings of an empty cell, a grey wall and a green goal."""
DIR_TO_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], np.int32)
"""MiniGrid's headings 0 right, 1 down, 2 left, 3 up as (dx, dy)."""
LEFT, RIGHT, FORWARD = 0, 1, 2


class JaxRoom(NamedTuple):
    """A room's constants: its encoded grid padded with walls by the view size on every side
    (``padded[x + VIEW, y + VIEW]`` is cell ``(x, y)``), its goal cell, start and episode
    length."""

    padded: jax.Array  # (size + 2 VIEW, size + 2 VIEW, 3) uint8
    goal: jax.Array  # (2,) int32
    start: jax.Array  # (2,) int32
    start_dir: int
    max_steps: int
    rewards: jax.Array  # (max_steps + 1,) float32: the goal reward after each step count


class RoomState(NamedTuple):
    """Where the agent is: its cell ``pos`` (x, y), heading ``dir`` and ``step_count``."""

    pos: jax.Array  # (2,) int32
    dir: jax.Array  # () int32
    step_count: jax.Array  # () int32


def make_jax_room(goal: str = "bottom_right", size: int = DEFAULT_SIZE,
                  agent_start_pos: tuple[int, int] | None = None, agent_start_dir: int = UP,
                  max_steps: int | None = None) -> JaxRoom:
    """The room :class:`otshare.envs.rooms.GoalRoomEnv` makes with these arguments (checked the
    same way)."""
    start = default_start(size, size) if agent_start_pos is None else tuple(agent_start_pos)
    max_steps = 4 * size**2 if max_steps is None and isinstance(size, int) else max_steps
    check_room_args(goal, size, start, agent_start_dir, max_steps)
    grid = np.empty((size, size, 3), np.uint8)
    grid[:] = EMPTY
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = WALL
    gx, gy = goal_cell(goal, size, size)
    grid[gx, gy] = GOAL
    padded = np.empty((size + 2 * VIEW, size + 2 * VIEW, 3), np.uint8)
    padded[:] = WALL  # MiniGrid's slice gives walls outside the grid
    padded[VIEW:VIEW + size, VIEW:VIEW + size] = grid
    # MiniGrid's float64 expression, operand for operand, rounded once to the stored float32
    rewards = (1 - 0.9 * (np.arange(max_steps + 1, dtype=np.float64) / max_steps)).astype(np.float32)
    return JaxRoom(jnp.asarray(padded), jnp.asarray((gx, gy), jnp.int32),
                   jnp.asarray(start, jnp.int32), int(agent_start_dir), int(max_steps),
                   jnp.asarray(rewards))


def _rotate_left(view: jax.Array) -> jax.Array:
    """MiniGrid's ``Grid.rotate_left`` of a view indexed ``[x, y]``: new ``[j, W - 1 - i]`` is
    old ``[i, j]``."""
    return jnp.transpose(view, (1, 0, 2))[:, ::-1]


def observe(room: JaxRoom, state: RoomState) -> jax.Array:
    """The agent's 7x7x3 view (MiniGrid's ``gen_obs`` with ``see_through_walls=True``): the
    view's square ahead of the agent (``get_view_exts``), rotated ``dir + 1`` times to the left,
    the agent's own cell shown empty."""
    x, y = state.pos[0], state.pos[1]
    half = VIEW // 2
    # top-left corner of the view square for headings right, down, left, up
    top_x = jnp.stack([x, x - half, x - VIEW + 1, x - half])[state.dir]
    top_y = jnp.stack([y - half, y, y - half, y - VIEW + 1])[state.dir]
    view = jax.lax.dynamic_slice(room.padded, (top_x + VIEW, top_y + VIEW, 0), (VIEW, VIEW, 3))
    view = jax.lax.fori_loop(0, state.dir + 1, lambda _, v: _rotate_left(v), view)
    return view.at[half, VIEW - 1].set(jnp.asarray(EMPTY, jnp.uint8))


def reset(room: JaxRoom, key: jax.Array | None = None) -> tuple[RoomState, jax.Array]:
    """The start state (the rooms start in one cell with one heading, so ``key`` is not used)
    and its view."""
    del key
    state = RoomState(room.start, jnp.asarray(room.start_dir, jnp.int32),
                      jnp.asarray(0, jnp.int32))
    return state, observe(room, state)


def step(room: JaxRoom, state: RoomState, action: jax.Array):
    """One step of action 0 (turn left), 1 (turn right) or 2 (forward), as MiniGrid's:
    ``(state, obs, reward, terminated, truncated)``. Forward moves unless the cell ahead is a
    wall; onto the goal it ends the episode with ``1 - 0.9 * step_count / max_steps``."""
    step_count = state.step_count + 1
    turned = jnp.where(action == LEFT, (state.dir - 1) % 4,
                       jnp.where(action == RIGHT, (state.dir + 1) % 4, state.dir))
    ahead = state.pos + jnp.asarray(DIR_TO_VEC)[state.dir]
    cell = room.padded[ahead[0] + VIEW, ahead[1] + VIEW, 0]
    moves = (action == FORWARD) & (cell != WALL[0])
    pos = jnp.where(moves, ahead, state.pos)
    terminated = moves & jnp.all(pos == room.goal)
    reward = jnp.where(terminated, room.rewards[jnp.minimum(step_count, room.max_steps)], 0.0)
    truncated = step_count >= room.max_steps
    new = RoomState(pos, turned.astype(jnp.int32), step_count)
    return new, observe(room, new), reward.astype(jnp.float32), terminated, truncated
