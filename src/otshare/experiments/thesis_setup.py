"""The thesis's experiments as data: their names, tasks, seeds, sharing rules and sizes.

:mod:`otshare.experiments.reproduce` builds its runs from these, and the report
(:mod:`otshare.experiments.report`) reads the same definitions to tell a thesis run from another
and to say which budget it judges. This module imports neither, so the reproduction imports the
report and the report never imports the reproduction.
"""

from __future__ import annotations

import dataclasses

__all__ = ["AGENT_COUNTS", "CORNERS", "CORNER_TASKS", "FULL", "LEFT_RIGHT_TASKS", "QUICK", "SIZES",
           "THESIS_EXPERIMENTS", "THESIS_PPO_SEEDS", "THESIS_RULES", "Sizes", "corner_of"]

THESIS_EXPERIMENTS: tuple[str, ...] = ("toy", "ppo-corner", "left-right", "multicolor")
"""The thesis's experiments, in the order they run and appear in the report."""

CORNER_TASKS: dict[str, str] = {
    "TopLeft": "OTShare/EmptyRoom-TopLeft-v0",
    "TopRight": "OTShare/EmptyRoom-TopRight-v0",
    "BottomRight": "OTShare/EmptyRoom-BottomRight-v0",
}
"""The corner rooms of Sec. 4.1.2 (thesis names without the ``MiniGrid-`` prefix) and their
task ids."""
CORNERS: tuple[str, ...] = tuple(CORNER_TASKS)
"""The corner rooms' thesis names, in the thesis's order."""

THESIS_PPO_SEEDS: tuple[int, ...] = (456, 579, 702, 825, 948)
"""The seeds of thesis Table 4.3."""

LEFT_RIGHT_TASKS: tuple[str, ...] = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
"""The rooms of Sec. 4.2.1 (Fig. 4.6)."""

THESIS_RULES: tuple[str, ...] = ("none", "full", "ot")
"""The sharing rules the thesis's SAC experiments compare (left-right, multicolor; Figs. 4.6,
4.8), in report order."""

AGENT_COUNTS: tuple[int, ...] = (2, 4, 6)
"""The numbers of multi-colour agents of Sec. 4.2.2 (Fig. 4.8)."""


def corner_of(task: str) -> str | None:
    """The thesis name of a corner room's task id (:data:`CORNER_TASKS`), None for another task.

    >>> corner_of("OTShare/EmptyRoom-TopRight-v0"), corner_of("OTShare/Room-Left-v0")
    ('TopRight', None)
    """
    return next((name for name, t in CORNER_TASKS.items() if t == task), None)


@dataclasses.dataclass(frozen=True)
class Sizes:
    """How big each experiment is (the full thesis settings, or the quick reduction)."""

    ppo_seeds: tuple[int, ...]
    ppo_steps: int  # per room
    ppo_eval_episodes: int
    left_right_seeds: tuple[int, ...]
    left_right_steps: int  # total, both agents
    multicolor_seeds: tuple[int, ...]
    multicolor_steps: int  # total, all agents
    eval_points: int  # evaluations per SAC run
    eval_episodes: int

    def steps(self, experiment: str) -> int:
        """Total environment steps of one run of the trained thesis ``experiment``
        (``ppo-corner``: one room; ``left-right``; ``multicolor``)."""
        return {"ppo-corner": self.ppo_steps, "left-right": self.left_right_steps,
                "multicolor": self.multicolor_steps}[experiment]


FULL = Sizes(
    ppo_seeds=THESIS_PPO_SEEDS, ppo_steps=100_000, ppo_eval_episodes=100,
    left_right_seeds=(0, 1), left_right_steps=100_000,
    multicolor_seeds=(0, 1, 2, 3), multicolor_steps=100_000,
    eval_points=25, eval_episodes=10,
)
"""The thesis's settings: Table 4.2 / 4.5, five PPO seeds, two left-right seeds, four multicolor."""

QUICK = Sizes(
    ppo_seeds=THESIS_PPO_SEEDS[:2], ppo_steps=15_000, ppo_eval_episodes=100,
    left_right_seeds=(0, 1), left_right_steps=4_000,
    multicolor_seeds=(0, 1), multicolor_steps=6_000,
    eval_points=10, eval_episodes=5,
)
"""Reduced for ``--quick`` (measured to fit 15 minutes on 2 cores, see docs/reproduce.md)."""

SIZES: dict[str, Sizes] = {"full": FULL, "quick": QUICK}
"""The sizes by name (kind ``sizes`` of :mod:`otshare.experiments.registry`)."""
