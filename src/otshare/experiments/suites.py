"""Built-in task suites for ``otshare compare --suite NAME`` and the beyond-the-thesis experiment.

A suite is a set of tasks with equal observation and action spaces, its declared groups (tasks
whose data should help each other), the learner setting that learns them, and a default budget.

=============  ===============================================================================
name           what, and where it comes from
=============  ===============================================================================
``mt3``        MOORE's MiniGrid MT3 (Hendawy et al., ICLR 2024; AhmedMagdyHendawy/MOORE,
               ``run_minigrid_ppo_mt.py``): LavaGapS7, RedBlueDoors-6x6, MemoryS11; stock ids,
               7x7x3 view, 7 actions. Three unrelated tasks: no groups.
``mt5``        MOORE's MT5: MT3 plus DoorKey-6x6 and DistShift1 (its order). Not in the
               experiment: five tasks at MT3's budget per task exceed its time budget.
``families``   two families of two tasks, declared as groups: green-goal corner rooms (goal top
               left, 7x7 and 8x8) and red-target multi-colour rooms (2 goals, red and green,
               7x7 and 8x8). Within a family the tasks are the same up to the room size; across
               families the data misleads: the green square is the goal of one family and a
               rewardless distractor of the other.
``conflict``   three multi-colour rooms with the same three goals (red, green, blue) and
               different targets: the same observations, conflicting rewards. The other tasks'
               own rewards (``source``) are wrong for the receiver, ``relabel`` is right.
``rooms``      the left and right rooms of thesis Sec. 4.2.1, small budget: the quick default.
``swap``       held out: two families of multi-colour rooms (red and green goal, 9x9
               and 10x10) with the targets swapped between them: across families the same
               observations and opposite rewards; within a family one task up to its size.
``sizes``      held out: one task (an empty room, goal bottom left) at three sizes,
               7x7, 8x8, 9x9, one group: sharing should clearly help.
``traps``      held out: two families of two-goal colour rooms (7x7 and
               8x8) where the goal of the other colour ends the episode unrewarded, targets red
               and green: across families the same step into the same square ends one task
               rewarded and the other not, so shared data with its own rewards should hurt.
``corners``    held out (second round): three empty 9x9 rooms, the goal in a different corner
               (top left, top right, bottom right), no groups: the same room and dynamics, so
               the other tasks' rows help where no goal is in view and mislead where one is.
``unequal``    held out (second round): three families of unequal size among three-goal
               trap rooms (red, green, blue goals; another colour's goal ends the episode
               unrewarded): target red at 7x7 and 8x8, green at 8x8, blue at 8x8. A red task
               has one helpful partner of three, a green or blue task none.
=============  ===============================================================================

The held-out suites were defined before any rule was run on them. ``swap``, ``sizes`` and
``traps`` hold tasks that the design suites (``families``, ``conflict``, ``rooms``) do not
(other room sizes, the green target among two goals, the bottom-left corner, the trap rooms).
``corners`` and ``unequal`` were added once rules had been designed on all six of the others,
from tasks none of them holds (the 9x9 top corners and the bottom-right corner; three-goal rooms
with traps). So a rule designed and tuned on the earlier suites is judged on tasks it never saw
(docs/protection.md).

The suites of otshare's own rooms learn with ``sac-stable`` (Table 4.5's SAC, ``thesis``,
collapses on them once a room is solved: docs/results/stability-2026-12-18). Pass ``--learner
thesis`` to compare on them with Table 4.5's SAC. The ``relabel`` reward label needs one-step
targets, so on these suites it needs ``--sac.n-step 1``.

``mt3`` and ``mt5`` learn with ``minigrid-al`` (docs/results/peer-2026-12-21,
docs/results/mt3-2026-12-21). A comparison folder made with ``minigrid-dqn``, their earlier
learner, is continued with ``--learner minigrid-dqn`` (``otshare compare`` names the flag).
"""

from __future__ import annotations

import dataclasses

from otshare.experiments.named import pick

__all__ = ["SUITES", "Suite", "get_suite"]


@dataclasses.dataclass(frozen=True)
class Suite:
    """A named task set.

    Attributes
    ----------
    name, description, source : str
    tasks : tuple of str
        Task strings as ``--tasks`` takes them.
    groups : tuple of str
        Declared groups as ``--groups`` takes them (empty: every task its own group).
    learner : str
        The learner setting (:data:`otshare.agents.settings.LEARNER_SETTINGS`) for these tasks.
    steps_per_task : int
        Default environment steps of each task (``total_steps = steps_per_task * len(tasks)``).
    """

    name: str
    tasks: tuple[str, ...]
    groups: tuple[str, ...]
    learner: str
    steps_per_task: int
    description: str
    source: str

    @property
    def total_steps(self) -> int:
        return self.steps_per_task * len(self.tasks)

    def train_config(self, steps_per_task: int | None = None, eval_points: int = 20,
                     eval_episodes: int = 10):
        """The :class:`~otshare.config.TrainConfig` that trains on this suite: its tasks, groups
        and learner setting, ``steps_per_task`` per task (default: the suite's), evaluated
        ``eval_points`` times per run on ``eval_episodes`` episodes. With the defaults these are
        the defaults of ``otshare compare --suite NAME``."""
        from otshare.agents.settings import learner_setting
        from otshare.config import TrainConfig, whole_rounds

        per_task = self.steps_per_task if steps_per_task is None else steps_per_task
        setting = learner_setting(self.learner)
        per_task, every = whole_rounds(per_task, max(1, per_task // eval_points),
                                       getattr(setting.hp, "num_envs", 1))
        return setting.apply(TrainConfig(
            tasks=self.tasks, groups=self.groups, total_steps=per_task * len(self.tasks),
            eval_every=every, eval_episodes=eval_episodes))


_MT3 = ("MiniGrid-LavaGapS7-v0", "MiniGrid-RedBlueDoors-6x6-v0", "MiniGrid-MemoryS11-v0")
_MC = "OTShare/MultiColorRoom-v0"

SUITES: dict[str, Suite] = {s.name: s for s in (
    Suite("mt3", _MT3, (), "minigrid-al", 200_000,
          "MOORE's MT3: lava gap, red-blue doors, memory (stock MiniGrid, 7 actions)",
          "Hendawy et al., ICLR 2024; github.com/AhmedMagdyHendawy/MOORE run_minigrid_ppo_mt.py"),
    Suite("mt5", ("MiniGrid-DoorKey-6x6-v0", "MiniGrid-LavaGapS7-v0",
                  "MiniGrid-RedBlueDoors-6x6-v0", "MiniGrid-DistShift1-v0",
                  "MiniGrid-MemoryS11-v0"), (), "minigrid-al", 200_000,
          "MOORE's MT5: MT3 plus door-key and distributional shift (stock MiniGrid, 7 actions)",
          "Hendawy et al., ICLR 2024; github.com/AhmedMagdyHendawy/MOORE run_minigrid_ppo_mt.py"),
    Suite("families", ("OTShare/EmptyRoom-TopLeft-v0", "OTShare/EmptyRoom-TopLeft-v0:size=8",
                       f"{_MC}:n_goals=2,target_color=red,size=7",
                       f"{_MC}:n_goals=2,target_color=red,size=8"),
          ("0+1", "2+3"), "sac-stable", 15_000,
          "two families with known structure: green-goal corner rooms, red-target colour rooms",
          "otshare (built from the thesis's rooms)"),
    Suite("conflict", tuple(f"{_MC}:n_goals=3,target_color={c}" for c in ("red", "green", "blue")),
          (), "sac-stable", 20_000,
          "same observations, conflicting rewards: one room, three target colours",
          "otshare (the thesis's multi-colour room, Sec. 4.2.2)"),
    Suite("rooms", ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"), (), "sac-stable", 1_500,
          "the thesis's left and right rooms at a small budget",
          "thesis Sec. 4.2.1"),
    Suite("swap", tuple(f"{_MC}:n_goals=2,target_color={c},size={n}"
                        for c in ("red", "green") for n in (9, 10)),
          ("0+1", "2+3"), "sac-stable", 15_000,
          "held out: same observations, swapped targets across two families of colour rooms",
          "otshare (held-out suite, defined before any rule ran on it)"),
    Suite("sizes", tuple(f"OTShare/EmptyRoom-BottomLeft-v0:size={n}" for n in (7, 8, 9)),
          ("0+1+2",), "sac-stable", 15_000,
          "held out: one empty-room task at three sizes, where sharing should help",
          "otshare (held-out suite, defined before any rule ran on it)"),
    Suite("traps", tuple(f"{_MC}:n_goals=2,target_color={c},size={n},wrong_goal_ends=True"
                         for c in ("red", "green") for n in (7, 8)),
          ("0+1", "2+3"), "sac-stable", 15_000,
          "held out: the other colour's goal is a trap; targets opposite across two families",
          "otshare (held-out suite, defined before any rule ran on it)"),
    Suite("corners", tuple(f"OTShare/EmptyRoom-{c}-v0:size=9"
                           for c in ("TopLeft", "TopRight", "BottomRight")),
          (), "sac-stable", 12_000,
          "held out: one empty room, the goal in three corners; rows help where no goal is seen",
          "otshare (held-out suite, defined before any rule ran on it)"),
    Suite("unequal", tuple(f"{_MC}:n_goals=3,target_color={c},size={n},wrong_goal_ends=True"
                           for c, n in (("red", 7), ("red", 8), ("green", 8), ("blue", 8))),
          ("0+1",), "sac-stable", 15_000,
          "held out: three families of unequal size (2, 1, 1) among three-goal trap rooms",
          "otshare (held-out suite, defined before any rule ran on it)"),
)}
"""Every built-in suite by name."""


def get_suite(name: str) -> Suite:
    """The suite called ``name``."""
    return pick("suite", SUITES, name)
