"""Named training presets: the thesis's settings, plus a tiny one for smoke tests.

A preset is a complete :class:`~otshare.config.TrainConfig` (the thesis's name their rule,
``ot``, and learner, Table 4.5's SAC, whatever ``otshare train`` recommends without one);
command-line flags given with ``--preset NAME`` override its fields. :func:`get_preset` is the
look-up; the command line lists the names through :mod:`otshare.experiments.registry`.

Each preset is built on first use: the names are known without building any (the command line's
``--help`` lists them, and the multi-colour presets' tasks import the environments).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping

from otshare.agents.config import PPOConfig, SACConfig
from otshare.config import TrainConfig
from otshare.experiments.named import pick
from otshare.experiments.thesis_setup import AGENT_COUNTS, CORNER_TASKS, LEFT_RIGHT_TASKS

__all__ = ["PRESETS", "get_preset", "multicolor_task_labels"]


def multicolor_task_labels(k: int) -> tuple[str, ...]:
    """Task strings of the thesis's multi-colour experiment with ``k`` agents (one colour each)."""
    from otshare.envs import multicolor_tasks

    return tuple(
        t.env_id + ":" + ",".join(f"{key}={value}" for key, value in t.kwargs.items())
        for t in multicolor_tasks(k)
    )


def _multicolor(k: int) -> Callable[[], TrainConfig]:
    # Sec. 4.2.2, Fig. 4.8: 2, 4 and 6 multi-colour agents, 100k steps in all.
    return lambda: TrainConfig(tasks=multicolor_task_labels(k), sharing="ot",
                               total_steps=100_000, sac=SACConfig())


_BUILDERS: dict[str, Callable[[], TrainConfig]] = {
    # Sec. 4.1.2: PPO alone on three corner rooms, Table 4.2, 100k steps each.
    "corner-ppo": lambda: TrainConfig(tasks=tuple(CORNER_TASKS.values()), algo="ppo",
                                      sharing="none", total_steps=3 * 100_000, ppo=PPOConfig()),
    # Sec. 4.2.1, Fig. 4.6: left and right rooms, SAC, Table 4.5.
    "left-right": lambda: TrainConfig(tasks=LEFT_RIGHT_TASKS, sharing="ot", total_steps=100_000,
                                      sac=SACConfig()),
    # A few seconds end to end: for tests and for trying the CLI.
    "tiny": lambda: TrainConfig(
        tasks=LEFT_RIGHT_TASKS,
        sharing="ot",
        total_steps=600,
        eval_every=150,
        eval_episodes=2,
        sac=SACConfig(buffer_size=500, batch_size=32, learning_starts=50),
    ),
    **{f"multicolor-{k}": _multicolor(k) for k in AGENT_COUNTS},
}


class _Presets(Mapping[str, TrainConfig]):
    """The presets by name, in name order; each built once, when first read."""

    def __init__(self, builders: Mapping[str, Callable[[], TrainConfig]]):
        self._builders = dict(sorted(builders.items()))
        self._built: dict[str, TrainConfig] = {}

    def __getitem__(self, name: str) -> TrainConfig:
        if name not in self._built:
            self._built[name] = self._builders[name]()  # KeyError for an unknown name
        return self._built[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._builders)

    def __len__(self) -> int:
        return len(self._builders)


PRESETS: Mapping[str, TrainConfig] = _Presets(_BUILDERS)
"""Every preset, in name order (the order ``--preset``'s error lists them)."""


def get_preset(name: str) -> TrainConfig:
    """The preset called ``name``."""
    return pick("preset", PRESETS, name)
