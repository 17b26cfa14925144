"""Named training presets: the thesis's settings, plus a tiny one for smoke tests.

A preset is a complete :class:`~otshare.config.TrainConfig` (the thesis's name their rule,
``ot``, and learner, Table 4.5's SAC, whatever ``otshare train`` recommends without one); command-line flags given with
``--preset NAME`` override its fields. :func:`get_preset` is the look-up; the command line lists
the names through :mod:`otshare.experiments.registry`. Imports no JAX (the command line's
``--help`` names the presets).
"""

from __future__ import annotations

from otshare.agents.config import PPOConfig, SACConfig
from otshare.config import TrainConfig
from otshare.experiments.named import pick

__all__ = ["PRESETS", "get_preset", "multicolor_task_labels"]


def multicolor_task_labels(k: int) -> tuple[str, ...]:
    """Task strings of the thesis's multi-colour experiment with ``k`` agents (one colour each)."""
    from otshare.envs import multicolor_tasks

    return tuple(
        t.env_id + ":" + ",".join(f"{key}={value}" for key, value in t.kwargs.items())
        for t in multicolor_tasks(k)
    )


def _presets() -> dict[str, TrainConfig]:
    corner = ("OTShare/EmptyRoom-TopLeft-v0", "OTShare/EmptyRoom-TopRight-v0",
              "OTShare/EmptyRoom-BottomRight-v0")
    presets = {
        # Sec. 4.1.2: PPO alone on three corner rooms, Table 4.2, 100k steps each.
        "corner-ppo": TrainConfig(tasks=corner, algo="ppo", sharing="none",
                                  total_steps=3 * 100_000, ppo=PPOConfig()),
        # Sec. 4.2.1, Fig. 4.6: left and right rooms, SAC, Table 4.5.
        "left-right": TrainConfig(tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"),
                                  sharing="ot", total_steps=100_000, sac=SACConfig()),
        # A few seconds end to end: for tests and for trying the CLI.
        "tiny": TrainConfig(
            tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"),
            sharing="ot",
            total_steps=600,
            eval_every=150,
            eval_episodes=2,
            sac=SACConfig(buffer_size=500, batch_size=32, learning_starts=50),
        ),
    }
    # Sec. 4.2.2, Fig. 4.8: 2, 4 and 6 multi-colour agents, 100k steps in all.
    for k in (2, 4, 6):
        presets[f"multicolor-{k}"] = TrainConfig(
            tasks=multicolor_task_labels(k), sharing="ot", total_steps=100_000, sac=SACConfig()
        )
    return presets


PRESETS: dict[str, TrainConfig] = dict(sorted(_presets().items()))
"""Every preset, in name order (the order ``--preset``'s error lists them)."""


def get_preset(name: str) -> TrainConfig:
    """The preset called ``name``."""
    return pick("preset", PRESETS, name)
