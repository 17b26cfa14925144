"""Shared helpers for the environment tests: headless pygame and a shortest-path planner."""

from __future__ import annotations

import os
from collections import deque

import pytest

# check_env also builds each id with render_mode="human"; keep pygame off any real display.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

LEFT, RIGHT, FORWARD = 0, 1, 2
DIR_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))


def plan_to(base, target: tuple[int, int], avoid: set[tuple[int, int]] = frozenset()) -> list[int]:
    """Shortest navigation-action sequence that takes the MiniGrid agent of ``base`` onto ``target``.

    Cells in ``avoid`` (e.g. the goal that would end the episode) and walls are never entered.
    """
    start = (tuple(int(v) for v in base.agent_pos), int(base.agent_dir))
    queue, seen = deque([(start, [])]), {start}
    while queue:
        ((x, y), d), path = queue.popleft()
        if (x, y) == tuple(target):
            return path
        dx, dy = DIR_VEC[d]
        moves = {LEFT: ((x, y), (d - 1) % 4), RIGHT: ((x, y), (d + 1) % 4)}
        cell = base.grid.get(x + dx, y + dy)
        nxt = (x + dx, y + dy)
        if (cell is None or cell.can_overlap()) and (nxt not in avoid or nxt == tuple(target)):
            moves[FORWARD] = (nxt, d)
        for action, state in moves.items():
            if state not in seen:
                seen.add(state)
                queue.append((state, path + [action]))
    raise AssertionError(f"no path to {target}")


@pytest.fixture
def plan():
    return plan_to
