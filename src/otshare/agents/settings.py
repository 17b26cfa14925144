"""Named learner settings: a learner and complete hyper-parameters of it, which a run (``--learner
NAME``) or a suite starts from.

==================  ==========================================================================
name                what
==================  ==========================================================================
``thesis``          thesis Table 4.5 (one-step targets, 10k buffer, 400 random steps); every
                    thesis experiment uses it
``sac-stable``      Table 4.5 without the entropy bonus in the critics' target (SACLite) and
                    with 3-step returns: the learner of otshare's own suites (``rooms``, the
                    main job's, and ``families``, ``conflict``, ``swap``, ``sizes``, ``traps``),
                    which
                    does not collapse once a room is solved (docs/results/stability-2026-12-18)
``minigrid-dqn``    for MiniGrid's stock tasks (the ``mt3``/``mt5`` suites' before ``minigrid-al``):
                    double/dueling 3-step DQN on MOORE's small CNN, 8 envs per task, an update
                    every 4th env step, 5000 random steps, epsilon over 15k updates (60k steps
                    per task)
``minigrid-al``     ``minigrid-dqn`` with the advantage-learning target (alpha 0.9, Bellemare
                    et al. 2016), which keeps its greedy policy from turning on the spot or
                    repeating a no-op (docs/agents.md); the ``mt3`` and ``mt5`` suites' learner
``minigrid-nstep``  SAC for MiniGrid's stock tasks before ``minigrid-dqn``: 5-step returns, a
                    100k buffer and 5000 uniformly random steps before learning; the rest as
                    Table 4.5
``dqn``             double/dueling 3-step DQN at :class:`~otshare.agents.config.DQNConfig`'s
                    defaults (SB3's DQN where it has one; not tuned here yet, docs/agents.md)
==================  ==========================================================================

Why ``minigrid-nstep`` (docs/agents.md has the measurements): with one-step targets, discrete SAC
scored 0 on MiniGrid-LavaGapS7 after 40k steps in each of the variants tried (Table 4.5; with a
100k buffer; and that with learning rate 3e-4, with target entropy 0.1 or 0.9 of log|A|, or with
5000 random steps first); its Q values decayed to ~0 once the few early, random successes were
rare in the buffer. Summing 5 rewards carries a rare goal reward back faster, the large buffer
keeps the early successes, the long warm-up collects more of them. Measured with the trainer, it
still does not learn LavaGapS7 or RedBlueDoors-6x6 within 40k steps (nor does our PPO); it
reaches MemoryS11's memoryless ceiling faster than Table 4.5.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from otshare.agents.config import DQNConfig, SACConfig
from otshare.errors import UserError

__all__ = ["LEARNER_SETTINGS", "LearnerSetting", "SAC_SETTINGS", "learner_setting",
           "recommended_learner", "sac_setting"]


@dataclasses.dataclass(frozen=True)
class LearnerSetting:
    """A learner (``TrainConfig.algo``), its hyper-parameters (the ``TrainConfig`` field of
    that name) and how its policy is evaluated: ``eval_greedy`` True for a value-based learner,
    whose policy is the greedy one (its sampled actions are its exploration), None to leave the
    run's choice as it is."""

    algo: str
    hp: Any
    eval_greedy: bool | None = None

    def apply(self, config):
        """``config`` with this learner, these hyper-parameters and this evaluation; a learner
        that trains each task alone gets ``sharing="none"``."""
        from otshare.agents.registry import get_learner

        changes = {"algo": self.algo, self.algo: self.hp}
        if not get_learner(self.algo).shares:
            changes["sharing"] = "none"
        if self.eval_greedy is not None:
            changes["eval_greedy"] = self.eval_greedy
        return dataclasses.replace(config, **changes)


_MINIGRID_DQN = DQNConfig(encoder="conv", num_envs=8, update_frequency=4, learning_starts=5_000,
                          exploration_updates=15_000)

LEARNER_SETTINGS: dict[str, LearnerSetting] = {
    "thesis": LearnerSetting("sac", SACConfig()),
    "sac-stable": LearnerSetting("sac", SACConfig(entropy_backup=False, n_step=3)),
    "minigrid-nstep": LearnerSetting(
        "sac", SACConfig(n_step=5, buffer_size=100_000, learning_starts=5_000)),
    "dqn": LearnerSetting("dqn", DQNConfig(), eval_greedy=True),
    "minigrid-dqn": LearnerSetting("dqn", _MINIGRID_DQN, eval_greedy=True),
    "minigrid-al": LearnerSetting("dqn", dataclasses.replace(_MINIGRID_DQN,
                                                             advantage_learning=0.9),
                                  eval_greedy=True),
}
"""Every named learner setting (``--learner``)."""

ROOMS_PREFIX = "OTShare/"
MINIGRID_PREFIXES = ("MiniGrid-", "BabyAI-")
"""How :func:`recommended_learner` tells the tasks apart: by their gymnasium ids."""


def recommended_learner(tasks) -> tuple[str, str]:
    """The learner setting the project recommends for ``tasks`` (task strings as ``--tasks``
    takes them), and why, for a run that names none:

    * otshare's rooms (``OTShare/...``): ``sac-stable``, which learns them and does not fall once
      a room is solved (0 of 25 runs on ``rooms``; Table 4.5's SAC fell in 14 of 15);
    * stock MiniGrid tasks (``MiniGrid-...``, ``BabyAI-...``, or with otshare's rooms):
      ``minigrid-al``, evaluated greedily, the best of otshare's learners on MOORE's MiniGrid
      tasks (docs/agents.md);
    * any other gymnasium task: ``sac-stable``, the project's stable SAC; no setting was measured
      on such tasks, so the reason says so.

    >>> recommended_learner(["OTShare/Room-Left-v0", "OTShare/Room-Right-v0"])[0]
    'sac-stable'
    >>> recommended_learner(["MiniGrid-Empty-5x5-v0", "MiniGrid-Empty-Random-5x5-v0"])[0]
    'minigrid-al'
    >>> recommended_learner(["CartPole-v1"])
    ('sac-stable', 'no setting was measured on tasks like these; sac-stable is the stable SAC of the rooms')
    """
    ids = [str(t).partition(":")[0] for t in tasks]
    if ids and all(i.startswith(ROOMS_PREFIX) for i in ids):
        return "sac-stable", ("the setting for otshare's rooms: it learns them and does not fall "
                              "once a room is solved, where Table 4.5's SAC does")
    if ids and all(i.startswith((ROOMS_PREFIX, *MINIGRID_PREFIXES)) for i in ids):
        return "minigrid-al", ("the setting for stock MiniGrid tasks, evaluated greedily: the "
                               "best of otshare's learners on MOORE's MiniGrid tasks")
    return "sac-stable", ("no setting was measured on tasks like these; sac-stable is the stable "
                          "SAC of the rooms")

SAC_SETTINGS: dict[str, SACConfig] = {
    name: s.hp for name, s in LEARNER_SETTINGS.items() if s.algo == "sac"}
"""The SAC ones, by name (their hyper-parameters)."""


def learner_setting(name: str) -> LearnerSetting:
    """The learner setting called ``name``; ``ValueError`` naming the known ones."""
    if name not in LEARNER_SETTINGS:
        raise UserError(f"unknown learner setting {name!r}; choose one of "
                         f"{', '.join(LEARNER_SETTINGS)}")
    return LEARNER_SETTINGS[name]


def sac_setting(name: str) -> SACConfig:
    """The SAC configuration called ``name`` (a key of :data:`SAC_SETTINGS`)."""
    setting = learner_setting(name)
    if setting.algo != "sac":
        raise UserError(f"learner setting {name!r} is a {setting.algo} setting, not a SAC one")
    return setting.hp
