"""The OTShare rooms (the corner and left/right rooms of :mod:`otshare.envs.rooms`, the
multi-colour room of :mod:`otshare.envs.multicolor`) as pure JAX functions.

``reset(room, key)`` and ``step(room, state, action)`` give what the MiniGrid room gives through
otshare's wrappers: the 7x7x3 egocentric view (MiniGrid's ``(object, colour, state)`` encoding,
indexed ``[x, y]``), the reward ``1 - 0.9 * step_count / max_steps`` on reaching the target
goal, the termination and the truncation at ``max_steps``, and the agent's cell. A room is one
constant :class:`JaxRoom` (close over it: its fields choose code paths); what changes is a
:class:`RoomState`, so the functions are jittable and ``vmap``-able over states, and an episode
can run inside a compiled program. A corner room is a room with one green goal and a fixed
layout; the multi-colour room draws its goals' cells, the agent's cell and heading at every
reset, as MiniGrid does (uniform over distinct free cells, heading uniform). The MiniGrid
rooms stay the reference (rendering, heatmaps, relabelling):
``tests/envs/test_jax_rooms.py`` checks every step of random action sequences against them.

Written here rather than taken from navix or xland-minigrid: the rooms are empty walled squares
with coloured goals, so their whole dynamics is a few array operations
(MiniGrid's ``gen_obs`` with ``see_through_walls=True``, which both rooms use, and its forward,
left and right actions), and neither library has these rooms with otshare's starts, headings,
rewards and ``wrong_goal_ends``; their general grid machinery (entities, rules, occlusion)
would be the larger part to check.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from minigrid.core.constants import COLOR_TO_IDX

from otshare.envs.multicolor import DEFAULT_MAX_STEPS, check_multicolor_args, goal_colors
from otshare.envs.multicolor import DEFAULT_SIZE as MULTICOLOR_SIZE
from otshare.envs.rooms import DEFAULT_SIZE, UP, check_room_args, default_start, goal_cell

__all__ = ["JaxRoom", "RoomState", "is_jax_room", "jax_room_of", "make_jax_multicolor",
           "make_jax_room", "observe", "reset", "step"]

VIEW = 7
"""MiniGrid's default ``agent_view_size``: the side of the egocentric view."""
EMPTY, WALL, GOAL = (1, 0, 0), (2, 5, 0), 8
"""MiniGrid's encodings of an empty cell and a grey wall, and its goal's object index."""
DIR_TO_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], np.int32)
"""MiniGrid's headings 0 right, 1 down, 2 left, 3 up as (dx, dy)."""
LEFT, RIGHT, FORWARD = 0, 1, 2


class JaxRoom(NamedTuple):
    """A room's constants: its walls padded with walls by the view size on every side
    (``padded[x + VIEW, y + VIEW]`` is cell ``(x, y)``), its goals' colours (MiniGrid's colour
    indices), the target colour, whether another colour's goal ends the episode, the fixed
    layout (start cell, heading, goal cells; None where drawn at reset), the episode length
    and MiniGrid's goal reward after each step count, rounded to float32 as the buffers store
    it."""

    padded: jax.Array  # (size + 2 VIEW, size + 2 VIEW, 3) uint8
    colors: jax.Array  # (n_goals,) int32
    target: int
    wrong_goal_ends: bool
    start: jax.Array | None  # (2,) int32
    start_dir: int | None
    goals: jax.Array | None  # (n_goals, 2) int32
    max_steps: int
    rewards: jax.Array  # (max_steps + 1,) float32


class RoomState(NamedTuple):
    """Where the agent is (its cell ``pos`` (x, y), heading ``dir``), its ``step_count``, and the
    cells of the goals (``goals[g]`` has colour ``room.colors[g]``)."""

    pos: jax.Array  # (2,) int32
    dir: jax.Array  # () int32
    step_count: jax.Array  # () int32
    goals: jax.Array  # (n_goals, 2) int32


def _room(size: int, colors, target: int, wrong_goal_ends: bool, max_steps: int, start=None,
          start_dir=None, goals=None) -> JaxRoom:
    padded = np.empty((size + 2 * VIEW, size + 2 * VIEW, 3), np.uint8)
    padded[:] = WALL  # MiniGrid's slice gives walls outside the grid
    padded[VIEW + 1:VIEW + size - 1, VIEW + 1:VIEW + size - 1] = EMPTY
    # MiniGrid's float64 expression, operand for operand, rounded once to float32
    rewards = (1 - 0.9 * (np.arange(max_steps + 1, dtype=np.float64) / max_steps))
    as_cells = (lambda c: None if c is None else jnp.asarray(c, jnp.int32))
    return JaxRoom(jnp.asarray(padded), jnp.asarray(colors, jnp.int32), int(target),
                   bool(wrong_goal_ends), as_cells(start),
                   None if start_dir is None else int(start_dir), as_cells(goals),
                   int(max_steps), jnp.asarray(rewards.astype(np.float32)))


def make_jax_room(goal: str = "bottom_right", size: int = DEFAULT_SIZE,
                  agent_start_pos: tuple[int, int] | None = None, agent_start_dir: int = UP,
                  max_steps: int | None = None) -> JaxRoom:
    """The room :class:`otshare.envs.rooms.GoalRoomEnv` makes with these arguments (checked the
    same way): one green goal, a fixed start."""
    start = default_start(size, size) if agent_start_pos is None else tuple(agent_start_pos)
    max_steps = 4 * size**2 if max_steps is None and isinstance(size, int) else max_steps
    check_room_args(goal, size, start, agent_start_dir, max_steps)
    green = COLOR_TO_IDX["green"]
    return _room(size, [green], green, False, max_steps, start, agent_start_dir,
                 [goal_cell(goal, size, size)])


def make_jax_multicolor(n_goals: int = 2, target_color: str = "red",
                        size: int = MULTICOLOR_SIZE, max_steps: int = DEFAULT_MAX_STEPS,
                        wrong_goal_ends: bool = False) -> JaxRoom:
    """The room :class:`otshare.envs.multicolor.MultiColorRoomEnv` makes with these arguments
    (checked the same way): goals of the first ``n_goals`` colours, layout drawn at reset."""
    check_multicolor_args(n_goals, target_color, size, max_steps)
    colors = [COLOR_TO_IDX[c] for c in goal_colors(n_goals)]
    return _room(size, colors, COLOR_TO_IDX[target_color], wrong_goal_ends, max_steps)


def _rotate_left(view: jax.Array) -> jax.Array:
    """MiniGrid's ``Grid.rotate_left`` of a view indexed ``[x, y]``: new ``[j, W - 1 - i]`` is
    old ``[i, j]``."""
    return jnp.transpose(view, (1, 0, 2))[:, ::-1]


def observe(room: JaxRoom, state: RoomState) -> jax.Array:
    """The agent's 7x7x3 view (MiniGrid's ``gen_obs`` with ``see_through_walls=True``): the
    view's square ahead of the agent (``get_view_exts``), rotated ``dir + 1`` times to the left,
    the agent's own cell shown empty (also on a goal, as MiniGrid shows it)."""
    codes = jnp.stack([jnp.full_like(room.colors, GOAL), room.colors,
                       jnp.zeros_like(room.colors)], axis=-1).astype(jnp.uint8)
    grid = room.padded.at[state.goals[:, 0] + VIEW, state.goals[:, 1] + VIEW].set(codes)
    x, y = state.pos[0], state.pos[1]
    half = VIEW // 2
    # top-left corner of the view square for headings right, down, left, up
    top_x = jnp.stack([x, x - half, x - VIEW + 1, x - half])[state.dir]
    top_y = jnp.stack([y - half, y, y - half, y - VIEW + 1])[state.dir]
    view = jax.lax.dynamic_slice(grid, (top_x + VIEW, top_y + VIEW, 0), (VIEW, VIEW, 3))
    view = jax.lax.fori_loop(0, state.dir + 1, lambda _, v: _rotate_left(v), view)
    return view.at[half, VIEW - 1].set(jnp.asarray(EMPTY, jnp.uint8))


def _layout(room: JaxRoom, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The goals' cells, the agent's cell and heading of a reset: the room's fixed ones, else
    distinct interior cells drawn uniformly (goals first, then the agent) and a uniform heading."""
    if room.goals is not None:
        return room.goals, room.start, jnp.asarray(room.start_dir, jnp.int32)
    inner = room.padded.shape[0] - 2 * VIEW - 2
    cells = jnp.stack(jnp.meshgrid(jnp.arange(1, inner + 1), jnp.arange(1, inner + 1),
                                   indexing="ij"), axis=-1).reshape(-1, 2).astype(jnp.int32)
    k_cells, k_dir = jax.random.split(key)
    drawn = cells[jax.random.permutation(k_cells, cells.shape[0])[:len(room.colors) + 1]]
    return drawn[:-1], drawn[-1], jax.random.randint(k_dir, (), 0, 4, jnp.int32)


def reset(room: JaxRoom, key: jax.Array | None = None) -> tuple[RoomState, jax.Array]:
    """A start state and its view (``key`` draws the layout of a room that has none fixed)."""
    goals, pos, heading = _layout(room, key)
    state = RoomState(pos, heading, jnp.asarray(0, jnp.int32), goals)
    return state, observe(room, state)


def step(room: JaxRoom, state: RoomState, action: jax.Array):
    """One step of action 0 (turn left), 1 (turn right) or 2 (forward), as MiniGrid's:
    ``(state, obs, reward, terminated, truncated)``. Forward moves unless the cell ahead is a
    wall; onto the target goal it ends the episode with ``1 - 0.9 * step_count / max_steps``,
    onto another colour's goal it ends it with 0 if ``wrong_goal_ends`` (else walks over it)."""
    step_count = state.step_count + 1
    turned = jnp.where(action == LEFT, (state.dir - 1) % 4,
                       jnp.where(action == RIGHT, (state.dir + 1) % 4, state.dir))
    ahead = state.pos + jnp.asarray(DIR_TO_VEC)[state.dir]
    moves = (action == FORWARD) & (room.padded[ahead[0] + VIEW, ahead[1] + VIEW, 0] != WALL[0])
    pos = jnp.where(moves, ahead, state.pos)
    on_goal = moves & jnp.all(state.goals == pos, axis=-1)  # (n_goals,)
    reached = jnp.any(on_goal & (room.colors == room.target))
    terminated = reached | (jnp.any(on_goal) & room.wrong_goal_ends)
    reward = jnp.where(reached, room.rewards[jnp.minimum(step_count, room.max_steps)], 0.0)
    truncated = step_count >= room.max_steps
    new = RoomState(pos, turned.astype(jnp.int32), step_count, state.goals)
    return new, observe(room, new), reward.astype(jnp.float32), terminated, truncated


_ROOM_IDS = {f"OTShare/{name}-v0": goal for name, goal in (
    ("EmptyRoom-TopLeft", "top_left"), ("EmptyRoom-TopRight", "top_right"),
    ("EmptyRoom-BottomLeft", "bottom_left"), ("EmptyRoom-BottomRight", "bottom_right"),
    ("Room-Left", "left"), ("Room-Right", "right"))}
MULTICOLOR_ID = "OTShare/MultiColorRoom-v0"
WRAPPER_DEFAULTS = {"obs": "image", "actions": "navigation"}
"""The view and action set the JAX rooms give (``otshare.envs.wrappers.wrap_minigrid``'s)."""


def is_jax_room(env_id: str, kwargs: dict) -> bool:
    """Whether :func:`jax_room_of` gives a JAX form of this task (without making it)."""
    if any(kwargs.get(name, default) != default for name, default in WRAPPER_DEFAULTS.items()):
        return False
    return env_id == MULTICOLOR_ID or env_id in _ROOM_IDS


def jax_room_of(env_id: str, kwargs: dict) -> JaxRoom | None:
    """The JAX form of the task ``gymnasium.make(env_id, **kwargs)`` makes, or None where it has
    none: an id that is not one of the OTShare rooms, or another view or action set than the
    default (``obs``, ``actions``). Arguments the room refuses raise as its maker does."""
    if not is_jax_room(env_id, kwargs):
        return None
    kwargs = {k: v for k, v in kwargs.items() if k not in WRAPPER_DEFAULTS}
    if env_id == MULTICOLOR_ID:
        return make_jax_multicolor(**kwargs)
    if env_id in _ROOM_IDS:
        return make_jax_room(_ROOM_IDS[env_id], **kwargs)
    return None
