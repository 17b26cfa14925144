"""The learner registry: the one place that knows which learners exist and how the trainer drives
each. Imports no JAX (the command line reads it).

A learner is a module of pure functions on typed state (``otshare.agents.sac``,
``otshare.agents.ppo``) plus one :class:`Learner` entry here. The trainer drives two kinds:

``replay`` (off-policy; takes part in sharing)
    trained in rounds (:mod:`otshare.train.round`): every task acts and stores into its replay
    buffer, then self and share updates on batches drawn from the buffers. The module provides
    ``init(key, spec, hp)``, ``act(state, obs, key, greedy)``, ``update_body(state, batch,
    weight, key) -> (state, metrics)`` (unjitted, so the trainer can ``vmap`` and fuse it),
    ``q_values(state, obs) -> (Q1, Q2)`` (for rules that need them, e.g. cds),
    ``critic_grad(state, batch)`` (the critic loss's gradient, for rules that need
    ``alignment``, e.g. align), ``td_errors(state, batch)`` (the critic's TD error per row,
    for rules that need ``td_errors``, e.g. agree), ``Batch`` and ``METRIC_NAMES``, and
    optionally ``restore(states)`` (a checkpoint's stacked states, written by an earlier
    otshare, in the module's current layout; :func:`restore_states`); its hyper-parameters are a subclass of
    :class:`~otshare.agents.config.ReplaySettings` (the buffer, batch, warm-up, replay ratio,
    envs per task, n-step, count bonus and discount).
``rollout`` (on-policy; each task alone, no sharing)
    trained task by task (:mod:`otshare.train.onpolicy`). The module provides ``init``, ``act``,
    ``act_step(state, obs, key, t) -> (action, log_prob, value)``, ``Rollout`` and
    ``update(state, rollout, key)``; its hyper-parameters carry ``num_steps``.

Adding a learner: write its module in ``otshare/agents/``, its hyper-parameters as a frozen
dataclass, add one entry to :data:`LEARNERS` and one field of that name to
:class:`otshare.config.TrainConfig`. Nothing in ``train/``, ``experiments/``, the CLI or the
reports names a learner.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from types import ModuleType
from typing import Any, Literal

from otshare.errors import UserError

__all__ = ["LEARNERS", "Learner", "get_learner", "learner_of", "restore_states"]

Kind = Literal["replay", "rollout"]


def _replay_parts(hp) -> str:
    """The replay settings a run's header shows; envs per task and the replay ratio only when
    they are not the thesis's one env and one update per step."""
    parts = f"n-step {hp.n_step}, buffer {hp.buffer_size}, batch {hp.batch_size}"
    if hp.num_envs > 1:
        parts += f", {hp.num_envs} envs per task"
    ratio = hp.gradient_steps / hp.update_frequency
    if ratio != 1:
        parts += f", {ratio:g} updates per step"
    return f"{parts}, {hp.learning_starts} random steps first"


def _describe_sac(hp) -> str:
    target = "" if hp.entropy_backup else "no entropy bonus in the target, "
    return f"SAC ({target}{_replay_parts(hp)})"


def _describe_dqn(hp) -> str:
    parts = [p for p, on in (("double", hp.double), ("dueling", hp.dueling)) if on]
    gap = f", advantage learning {hp.advantage_learning:g}" if hp.advantage_learning else ""
    return f"DQN ({' '.join(parts) or 'plain'}{gap}, {_replay_parts(hp)})"


def _describe_ppo(hp) -> str:
    return "PPO (each task alone)"


@dataclasses.dataclass(frozen=True)
class Learner:
    """One learner the trainer can drive.

    Attributes
    ----------
    name : str
        Its ``TrainConfig.algo`` value, and the ``TrainConfig`` field holding its
        hyper-parameters.
    module : str
        The module of its pure functions.
    kind : {"replay", "rollout"}
        How the trainer drives it (module docstring); only replay learners share.
    describe : callable
        Its hyper-parameters -> the phrase of a run's opening line.
    """

    name: str
    module: str
    kind: Kind
    describe: Callable[[Any], str]

    @property
    def shares(self) -> bool:
        """Whether it takes part in sharing (replay learners do)."""
        return self.kind == "replay"

    def hyper(self, config) -> Any:
        """Its hyper-parameters in a ``TrainConfig``."""
        return getattr(config, self.name)

    def load(self) -> ModuleType:
        """Its module (imported on first use: it imports JAX)."""
        return importlib.import_module(self.module)


LEARNERS: dict[str, Learner] = {
    "sac": Learner("sac", "otshare.agents.sac", "replay", _describe_sac),
    "ppo": Learner("ppo", "otshare.agents.ppo", "rollout", _describe_ppo),
    "dqn": Learner("dqn", "otshare.agents.dqn", "replay", _describe_dqn),
}
"""Every learner, by ``TrainConfig.algo``."""


def get_learner(name: str) -> Learner:
    """The learner called ``name``; ``ValueError`` naming the known ones."""
    if name not in LEARNERS:
        raise UserError(f"unknown learner {name!r}; choose one of {', '.join(LEARNERS)}")
    return LEARNERS[name]


def learner_of(config) -> Learner:
    """The learner of a ``TrainConfig``."""
    return get_learner(config.algo)


def restore_states(module: ModuleType, states: Any) -> Any:
    """A checkpoint's learner states in ``module``'s current layout: ``module.restore(states)``
    where the module has one (a layout changed after checkpoints were written), else ``states``."""
    restore = getattr(module, "restore", None)
    return states if restore is None else restore(states)
