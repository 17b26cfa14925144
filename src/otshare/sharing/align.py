"""``align``: gradient alignment (after PCGrad's conflict test, Yu et al. 2020).

``w = clip(cos(g_own, g_shared) / max(cos(g_own, g_second), floor), 0, max_weight)`` with
``g_x`` the receiver's critic-loss gradient on batch ``x`` (its own batch, a second own batch,
the shared batch with the run's reward label): the analogue of Algorithm 6's ``D_self /
D_share`` in the receiver's gradient space, 0 for a batch that would pull its critic at right
angles to or against its own data. Per batch.

The gradients are measured every ``AlignConfig.every`` update rounds; between, each (receiver,
partner) pair keeps its last measured cosines, the rule's state (:class:`AlignMemory`).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from otshare import checks
from otshare.errors import UserError
from otshare.sharing.protocol import RuleEntry, RuleInputs, ShareDecision

__all__ = ["ALIGN", "AlignConfig", "AlignMemory", "AlignRule", "align_weight",
           "alignment_due", "new_align_memory"]


@dataclasses.dataclass(frozen=True)
class AlignConfig:
    """Options of the align rule (gradient alignment; docs/train.md)."""

    floor: float = 0.1
    """Least cos(g_own, g_second) the weight divides by: w = clip(cos_share / max(cos_self, floor), 0, max_weight)."""
    max_weight: float = 1.0
    """Upper clip of the align weight."""
    every: int = 1
    """Measure the gradients every this many update rounds; between, each (receiver, partner) pair keeps its last measured cosines (a pair not measured yet is measured when drawn). 1 measures every round."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        if not 0.0 < self.floor <= 1.0:
            raise UserError(f"align floor must be in (0, 1], got {self.floor}")
        if not self.max_weight > 0:
            raise UserError(f"align max_weight must be > 0, got {self.max_weight}")
        if not self.every >= 1:
            raise UserError(f"align every must be a whole number >= 1, got {self.every}")


def align_weight(cos_self: np.ndarray, cos_share: np.ndarray, floor: float,
                 max_weight: float) -> np.ndarray:
    """``clip(cos_share / max(cos_self, floor), 0, max_weight)`` elementwise: a shared batch
    counts as much as its gradient agrees with the receiver's own, measured against how well two
    of the receiver's own batches agree; a gradient at right angles or opposed counts 0.

    >>> align_weight(np.array([0.5, 0.5, 0.5, 0.01]), np.array([0.5, 0.25, -0.3, 0.05]), 0.1, 1.0)
    array([1. , 0.5, 0. , 0.5])
    """
    cos_self = np.maximum(np.asarray(cos_self, np.float64), floor)
    return np.clip(np.asarray(cos_share, np.float64) / cos_self, 0.0, max_weight)


class AlignMemory(NamedTuple):
    """The last measured cosines per (receiver, partner) pair: ``self_cos[i, j]`` and
    ``share_cos[i, j]`` are receiver i's ``cos(g_own, g_second)`` and ``cos(g_own, g_shared)``
    the last time j's batch was measured for it (NaN: never); ``rounds`` (a 0-d int array)
    counts the update rounds that ran the rule."""

    self_cos: np.ndarray
    share_cos: np.ndarray
    rounds: np.ndarray


def new_align_memory(n: int) -> AlignMemory:
    """Nothing measured yet, for ``n`` tasks."""
    return AlignMemory(np.full((n, n), np.nan), np.full((n, n), np.nan), np.zeros((), np.int64))


def alignment_due(memory: AlignMemory, receivers: np.ndarray, others: np.ndarray,
                  every: int) -> bool:
    """Whether this round measures the alignments: every ``every``-th round, and whenever a
    drawn pair has never been measured.

    >>> m = new_align_memory(2)
    >>> alignment_due(m, np.array([0, 1]), np.array([1, 0]), every=4)
    True
    >>> m = AlignMemory(m.self_cos, np.full((2, 2), 0.5), np.int64(1))
    >>> alignment_due(m, np.array([0, 1]), np.array([1, 0]), every=4)
    False
    >>> alignment_due(m._replace(rounds=np.int64(4)), np.array([0, 1]), np.array([1, 0]), every=4)
    True
    """
    return (int(memory.rounds) % every == 0
            or bool(np.isnan(memory.share_cos[receivers, others]).any()))


class AlignRule:
    """The ``align`` rule with its options (module docstring)."""

    needs = frozenset({"alignment"})

    def __init__(self, options: AlignConfig | None = None):
        self.config = options or AlignConfig()

    def init_state(self, n_tasks: int) -> AlignMemory:
        return new_align_memory(n_tasks)

    def needs_now(self, state: AlignMemory, receivers: np.ndarray,
                  others: np.ndarray) -> frozenset:
        due = alignment_due(state, receivers, others, self.config.every)
        return self.needs if due else frozenset()

    def __call__(self, inputs: RuleInputs, state: AlignMemory,
                 rng: np.random.Generator) -> tuple[ShareDecision, AlignMemory]:
        self_cos, share_cos = state.self_cos.copy(), state.share_cos.copy()
        pairs = inputs.receiver, inputs.other
        if inputs.align_self is not None:  # measured this round (needs_now)
            cos_self = np.asarray(inputs.align_self, np.float64)
            cos_share = np.asarray(inputs.align_share, np.float64)
            self_cos[pairs], share_cos[pairs] = cos_self, cos_share
        else:  # each pair's last measured cosines
            cos_self, cos_share = self_cos[pairs], share_cos[pairs]
        weight = align_weight(cos_self, cos_share, self.config.floor, self.config.max_weight)
        state = AlignMemory(self_cos, share_cos, np.asarray(state.rounds + 1, np.int64))
        # logged as cosine distances, 1 - cos, in the d_self / d_share columns
        return ShareDecision(weight, 1.0 - cos_self, 1.0 - cos_share), state


ALIGN = RuleEntry("align", "w = clip(cos(g_own, g_shared) / max(cos(g_own, g_second), floor)), "
                  "critic-gradient alignment", make=AlignRule, options_field="align",
                  colour="tab:red")
