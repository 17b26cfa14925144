"""Named learner settings: a learner and complete hyper-parameters of it, which a run (``--learner
NAME``) or a suite starts from.

==================  ==========================================================================
name                what
==================  ==========================================================================
``thesis``          thesis Table 4.5 (one-step targets, 10k buffer, 400 random steps); every
                    thesis experiment uses it
``sac-stable``      Table 4.5 without the entropy bonus in the critics' target (SACLite) and
                    with 3-step returns: the learner of otshare's own suites (``rooms``, the
                    main job's, and ``families``, ``conflict``, ``swap``, ``sizes``), which
                    does not collapse once a room is solved (docs/results/stability-2026-12-18)
``minigrid-dqn``    for MiniGrid's stock tasks (the ``mt3``/``mt5`` suites' until 2026-12-21):
                    double/dueling 3-step DQN on MOORE's small CNN, 8 envs per task, an update
                    every 4th env step, 5000 random steps, epsilon over 15k updates (60k steps
                    per task)
``minigrid-al``     ``minigrid-dqn`` with the advantage-learning target (alpha 0.9, Bellemare
                    et al. 2016), which keeps its greedy policy from turning on the spot or
                    repeating a no-op (docs/agents.md, "Advantage learning"); the ``mt3`` and
                    ``mt5`` suites' since 2026-12-21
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

__all__ = ["LEARNER_SETTINGS", "LearnerSetting", "SAC_SETTINGS", "learner_setting", "sac_setting"]


@dataclasses.dataclass(frozen=True)
class LearnerSetting:
    """A learner (``TrainConfig.algo``) and its hyper-parameters (the ``TrainConfig`` field of
    that name)."""

    algo: str
    hp: Any

    def apply(self, config):
        """``config`` with this learner and these hyper-parameters; a learner that trains each
        task alone gets ``sharing="none"``."""
        from otshare.agents.registry import get_learner

        changes = {"algo": self.algo, self.algo: self.hp}
        if not get_learner(self.algo).shares:
            changes["sharing"] = "none"
        return dataclasses.replace(config, **changes)


_MINIGRID_DQN = DQNConfig(encoder="conv", num_envs=8, update_frequency=4, learning_starts=5_000,
                          exploration_updates=15_000)

LEARNER_SETTINGS: dict[str, LearnerSetting] = {
    "thesis": LearnerSetting("sac", SACConfig()),
    "sac-stable": LearnerSetting("sac", SACConfig(entropy_backup=False, n_step=3)),
    "minigrid-nstep": LearnerSetting(
        "sac", SACConfig(n_step=5, buffer_size=100_000, learning_starts=5_000)),
    "dqn": LearnerSetting("dqn", DQNConfig()),
    "minigrid-dqn": LearnerSetting("dqn", _MINIGRID_DQN),
    "minigrid-al": LearnerSetting("dqn", dataclasses.replace(_MINIGRID_DQN,
                                                             advantage_learning=0.9)),
}
"""Every named learner setting (``--learner``)."""

SAC_SETTINGS: dict[str, SACConfig] = {
    name: s.hp for name, s in LEARNER_SETTINGS.items() if s.algo == "sac"}
"""The SAC ones, by name (their hyper-parameters)."""


def learner_setting(name: str) -> LearnerSetting:
    """The learner setting called ``name``; ``ValueError`` naming the known ones."""
    if name not in LEARNER_SETTINGS:
        raise ValueError(f"unknown learner setting {name!r}; choose one of "
                         f"{', '.join(LEARNER_SETTINGS)}")
    return LEARNER_SETTINGS[name]


def sac_setting(name: str) -> SACConfig:
    """The SAC configuration called ``name`` (a key of :data:`SAC_SETTINGS`)."""
    setting = learner_setting(name)
    if setting.algo != "sac":
        raise ValueError(f"learner setting {name!r} is a {setting.algo} setting, not a SAC one")
    return setting.hp
