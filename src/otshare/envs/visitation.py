r"""State-visitation distributions over the cells of a MiniGrid room, and their heatmaps.

Definition (thesis Sec. 4.1, Fig. 4.1 and 4.4). For one episode :math:`s_0, a_0, s_1, \dots, s_T`
(``s_0`` from ``reset``, ``s_T`` the state after the last step, whether the episode terminated or was
truncated), let :math:`c_t` be the agent's cell in :math:`s_t`. The episode's visitation is

.. math::

    d_e(x, y) = \frac{1}{T} \sum_{t=1}^{T} \mathbb{1}[c_t = (x, y)],

that is every state *after* a step is counted, turns included (a turn leaves the agent in its cell),
and the start state is not (thesis Fig. 4.1: the common origin carries no mass). With
``include_start=True`` the sum runs from ``t = 0`` and is divided by ``T + 1``. The distribution of a
policy is the mean over ``N`` episodes, :math:`d = \frac{1}{N} \sum_e d_e`, so every episode weighs
the same whatever its length. Cells are ``(x, y)`` = (column, row), row 0 at the top, and the grid has
MiniGrid's shape ``(width, height)``: ``probs[x, y]``.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from minigrid.core.constants import COLORS
from minigrid.minigrid_env import MiniGridEnv

from otshare.errors import UserError

__all__ = [
    "Policy",
    "Visitation",
    "draw_heatmap",
    "heatmap_figure",
    "random_policy",
    "room_layout",
    "save_heatmaps",
    "state_visitation",
    "to_points_weights",
]

Policy = Callable[[Any], Any]
"""Any callable ``obs -> action``."""


@dataclass(frozen=True)
class Visitation:
    """The state-visitation distribution of a policy over a room's cells.

    Attributes
    ----------
    probs : ndarray of float64, shape (width, height)
        ``probs[x, y]``: probability of cell ``(x, y)`` (see the module docstring); sums to 1.
    counts : ndarray of int64, shape (width, height)
        Raw number of counted states per cell, summed over episodes.
    walls : ndarray of bool, shape (width, height)
        Wall cells of the room (of the first episode).
    goals : tuple of (x, y, colour)
        Goal cells of the first episode (in the multi-colour room they move every episode).
    episode_returns : ndarray of float64, shape (episodes,)
        Undiscounted return of each episode.
    episode_lengths : ndarray of int64, shape (episodes,)
        Steps ``T`` of each episode.
    include_start : bool
        Whether the start state of each episode was counted.
    """

    probs: np.ndarray
    counts: np.ndarray
    walls: np.ndarray
    goals: tuple[tuple[int, int, str], ...]
    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    include_start: bool

    @property
    def episodes(self) -> int:
        """Number of episodes rolled out."""
        return len(self.episode_lengths)

    @property
    def shape(self) -> tuple[int, int]:
        """``(width, height)`` of the room."""
        return self.probs.shape


def _minigrid(env: gym.Env) -> MiniGridEnv:
    base = env.unwrapped
    if not isinstance(base, MiniGridEnv):
        raise UserError(f"env must be a (wrapped) MiniGridEnv, got {type(base).__name__}")
    return base


def room_layout(env: gym.Env) -> tuple[np.ndarray, tuple[tuple[int, int, str], ...]]:
    """Return the wall mask ``(width, height)`` and the goals ``(x, y, colour)`` of a reset room."""
    grid = _minigrid(env).grid
    walls = np.zeros((grid.width, grid.height), dtype=bool)
    goals = []
    for x in range(grid.width):
        for y in range(grid.height):
            cell = grid.get(x, y)
            if cell is not None and cell.type == "wall":
                walls[x, y] = True
            elif cell is not None and cell.type == "goal":
                goals.append((x, y, cell.color))
    return walls, tuple(goals)


def random_policy(action_space: gym.Space, seed: int | None = None) -> Policy:
    """Return a policy that ignores the observation and samples ``action_space`` uniformly.

    It owns its generator (``numpy.random.default_rng(seed)``), so it is reproducible and does not
    touch the space's or the environment's random state.
    """
    if not isinstance(action_space, gym.spaces.Discrete):
        raise UserError(f"action_space must be Discrete, got {action_space}")
    rng = np.random.default_rng(seed)
    n, start = int(action_space.n), int(action_space.start)
    return lambda obs: int(start + rng.integers(n))


def state_visitation(
    env: gym.Env,
    policy: Policy,
    episodes: int,
    seed: int | None = None,
    include_start: bool = False,
) -> Visitation:
    """Roll out ``policy`` in ``env`` for ``episodes`` episodes and return its state visitation.

    Parameters
    ----------
    env : gymnasium.Env
        A MiniGrid environment (``env.unwrapped`` a ``MiniGridEnv``), e.g. ``gymnasium.make(id)``.
        The agent's cell is read from ``env.unwrapped.agent_pos``.
    policy : callable
        ``obs -> action``.
    episodes : int
        Number of episodes, >= 1; each runs until terminated or truncated.
    seed : int, optional
        The first episode is ``env.reset(seed=seed)``, the next ones ``env.reset()``, so the same seed
        and policy give the same result.
    include_start : bool, default False
        Count the start state of each episode too (see the module docstring).

    Returns
    -------
    Visitation
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise UserError(f"episodes={episodes!r} is invalid; allowed: an integer >= 1")
    base = _minigrid(env)
    probs = np.zeros((base.width, base.height))
    counts = np.zeros((base.width, base.height), dtype=np.int64)
    returns, lengths = np.zeros(episodes), np.zeros(episodes, dtype=np.int64)
    layout = None
    for e in range(episodes):
        obs, _ = env.reset(seed=seed) if e == 0 else env.reset()
        if layout is None:
            layout = room_layout(env)
        episode = np.zeros_like(counts)
        if include_start:
            episode[tuple(base.agent_pos)] += 1
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            episode[tuple(base.agent_pos)] += 1
            returns[e] += float(reward)
            lengths[e] += 1
            done = terminated or truncated
        counts += episode
        probs += episode / episode.sum()
    walls, goals = layout
    return Visitation(probs / episodes, counts, walls, goals, returns, lengths, include_start)


def to_points_weights(visitation: Visitation, drop_zero: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Convert a visitation to a discrete measure for OT: support points and their weights.

    Parameters
    ----------
    visitation : Visitation
    drop_zero : bool, default True
        Keep only cells with positive probability; otherwise return every cell of the grid.

    Returns
    -------
    points : ndarray of float64, shape (n, 2)
        Cell coordinates ``(x, y)``, in ``numpy.nonzero`` (x-major) order.
    weights : ndarray of float64, shape (n,)
        Their probabilities, summing to 1.

    Examples
    --------
    With the cost ``ot.dist(p, q, metric="cityblock")`` these give the thesis's Manhattan ground cost.
    """
    probs = visitation.probs
    mask = probs > 0 if drop_zero else np.ones(probs.shape, dtype=bool)
    xs, ys = np.nonzero(mask)
    points = np.stack([xs, ys], axis=1).astype(np.float64)
    weights = probs[xs, ys].astype(np.float64)
    return points, weights / weights.sum()


def draw_heatmap(ax: Axes, visitation: Visitation, title: str | None = None, vmax: float | None = None):
    """Draw one visitation heatmap on ``ax``: walls dark grey, goals outlined in their colour.

    Returns the ``AxesImage`` (for a colour bar).
    """
    width, height = visitation.shape
    heat = np.ma.masked_array(visitation.probs.T, mask=visitation.walls.T)  # rows = y
    image = ax.imshow(heat, cmap=colormaps["magma"], vmin=0.0, vmax=vmax or float(heat.max()), origin="upper")
    walls = np.ma.masked_array(np.ones_like(visitation.probs.T), mask=~visitation.walls.T)
    ax.imshow(walls, cmap=ListedColormap(["#4d4d4d"]), vmin=0, vmax=1, origin="upper")
    for x, y, color in visitation.goals:
        rgb = COLORS.get(color, np.array([0, 255, 0])) / 255.0
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, edgecolor=rgb, linewidth=3))
    ax.set_xticks(range(width))
    ax.set_yticks(range(height))
    ax.tick_params(labelsize=6)
    if title:
        ax.set_title(title, fontsize=9)
    return image


def heatmap_figure(
    visitations: Visitation | Sequence[Visitation],
    titles: Sequence[str] | None = None,
    shared_scale: bool = False,
) -> Figure:
    """Return a figure with the heatmaps of one or several policies side by side.

    Parameters
    ----------
    visitations : Visitation or sequence of Visitation
    titles : sequence of str, optional
        One per visitation.
    shared_scale : bool, default False
        One colour scale for all panels (compare intensities) instead of one per panel.
    """
    items = [visitations] if isinstance(visitations, Visitation) else list(visitations)
    if not items:
        raise UserError("visitations is empty; pass at least one Visitation")
    if titles is not None and len(titles) != len(items):
        raise UserError(f"titles has {len(titles)} entries for {len(items)} visitations; give one each")
    vmax = max(float(v.probs.max()) for v in items) if shared_scale else None
    fig = Figure(figsize=(3.2 * len(items), 3.0), layout="constrained")
    axes = fig.subplots(1, len(items), squeeze=False)[0]
    for i, (ax, vis) in enumerate(zip(axes, items)):
        image = draw_heatmap(ax, vis, None if titles is None else titles[i], vmax)
        fig.colorbar(image, ax=ax, shrink=0.8)
    return fig


def save_heatmaps(
    visitations: Visitation | Sequence[Visitation],
    out: pathlib.Path | str,
    titles: Sequence[str] | None = None,
    shared_scale: bool = False,
    dpi: int = 120,
) -> pathlib.Path:
    """Write :func:`heatmap_figure` to ``out`` (PNG; parent folders are created) and return the path."""
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    heatmap_figure(visitations, titles, shared_scale).savefig(out, dpi=dpi)
    return out
