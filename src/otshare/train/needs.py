"""The needs providers: what a sharing rule declares it needs (:data:`otshare.sharing.NEEDS`),
computed for the ``k * n`` (receiver, other task) pairs of an update round.

:data:`PROVIDERS` maps each need to the function that computes its :class:`RuleInputs` fields;
:func:`rule_inputs_for` calls those of the round's needs, in the order of :data:`PROVIDERS`
(the order in which they draw from the run's generator), and nothing else. Pair ``p = s * n +
i`` is receiver ``i`` with its ``s``-th partner.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, NamedTuple

import numpy as np

from otshare.errors import UserError
from otshare.sharing.protocol import RuleInputs
from otshare.train.buffer import Transitions, sample, sample_field
from otshare.train.steps import to_batch

if TYPE_CHECKING:
    from otshare.train.round import RoundContext

__all__ = ["LABELLED_NEEDS", "PROVIDERS", "Draw", "feature_field", "feature_values",
           "rule_inputs_for"]


class Draw(NamedTuple):
    """The batches of one update round: ``own`` (n, B) transitions of every task's buffer and
    ``batch``, the learner's batch of them (the self update's); ``shared`` (k * n, B), one batch
    of each pair's other task; the pairs' ``receivers`` and ``others`` (k * n,); ``partners``,
    the partners per receiver (``k``)."""

    own: Transitions
    batch: Any
    shared: Transitions
    receivers: np.ndarray
    others: np.ndarray
    partners: int


def feature_field(kind: str) -> str:
    """The stored field the features are taken from (``obs`` or ``position``)."""
    return "position" if kind == "position" else "obs"


def feature_values(values: np.ndarray, kind: str) -> np.ndarray:
    """(tasks, B, F) float32 features from a sampled ``feature_field(kind)`` array."""
    if kind == "position":
        if np.isnan(values).any():
            raise UserError(
                "features=position needs tasks that report info['agent_pos']; use features=obs"
            )
        return values
    return values.reshape(values.shape[0], values.shape[1], -1).astype(np.float32)


def provide_features(state, ctx: RoundContext, draw: Draw, share_batches) -> dict:
    """``own``, ``own_second``, ``shared``: the rule's features (``rule.features``) of the
    receiver's own batch, of a second own batch (only the measured field is gathered) and of the
    shared batch."""
    kind, k, n = ctx.rule.features, draw.partners, state.n_tasks
    field = feature_field(kind)
    tasks = np.concatenate([np.arange(n)] * k)
    second = sample_field(state.buffers, field, tasks, ctx.hp.batch_size, state.rng)
    own = feature_values(getattr(draw.own, field), kind)
    return {"own": np.concatenate([own] * k) if k > 1 else own,
            "own_second": feature_values(second, kind),
            "shared": feature_values(getattr(draw.shared, field), kind)}


def provide_q_values(state, ctx: RoundContext, draw: Draw, share_batches) -> dict:
    """``q_own``, ``q_shared``: the receivers' online Q1 (after this round's self update) on
    their own batch and on each shared batch."""
    k, n, shared = draw.partners, state.n_tasks, draw.shared
    q = np.asarray(ctx.steps.q_values(state.learners, draw.own.obs, draw.own.action,
                                      shared.obs.reshape((k, n) + shared.obs.shape[1:]),
                                      shared.action.reshape(k, n, -1)))
    return {"q_own": np.tile(q[:, 0], (k, 1)),
            "q_shared": q[:, 1:].transpose(1, 0, 2).reshape(k * n, -1)}


def provide_alignment(state, ctx: RoundContext, draw: Draw, share_batches) -> dict:
    """``align_self``, ``align_share``: the cosines of the receivers' critic gradients (after
    this round's self update) on the self update's batch with a second own batch (whole: its
    gradient needs every field) and with the labelled shared batches ``share_batches``."""
    k, n = draw.partners, state.n_tasks
    second = to_batch(ctx.learner, sample(state.buffers, np.arange(n), ctx.hp.batch_size,
                                          state.rng), ctx.gamma)
    cos_self, cos_share = (np.asarray(x, np.float64) for x in ctx.steps.alignment(
        state.learners, draw.batch, second, share_batches))
    return {"align_self": np.tile(cos_self, k), "align_share": cos_share.T.reshape(k * n)}


def provide_td_errors(state, ctx: RoundContext, draw: Draw, share_batches) -> dict:
    """``td_own``, ``td_shared``: the receivers' TD errors (after this round's self update) on
    every row of their own batch (the self update's) and of the labelled shared batches
    ``share_batches``."""
    k, n = draw.partners, state.n_tasks
    td = np.asarray(ctx.steps.td_errors(state.learners, draw.batch, share_batches))
    return {"td_own": np.tile(td[:, 0], (k, 1)),
            "td_shared": td[:, 1:].transpose(1, 0, 2).reshape(k * n, -1)}


PROVIDERS: dict[str, Callable[..., dict]] = {
    "features": provide_features,
    "q_values": provide_q_values,
    "alignment": provide_alignment,
    "td_errors": provide_td_errors,
}
"""``need -> provider(state, ctx, draw, share_batches) -> {RuleInputs field: value}``."""

LABELLED_NEEDS = frozenset({"alignment", "td_errors"})
"""The needs measured on the shared batches with the run's reward label (the rows the share
update will see), so that the round labels them before the rule runs."""


def rule_inputs_for(state, ctx: RoundContext, draw: Draw, needs: frozenset,
                    share_batches=None) -> RuleInputs:
    """The rule's inputs for the round's pairs: what ``needs`` asks for (features empty, of
    shape (k * n, 0, 0), and the rest None where not asked), and the task groups."""
    empty = np.zeros((len(draw.receivers), 0, 0), np.float32)
    fields = {"own": empty, "own_second": empty, "shared": empty}
    for need, provide in PROVIDERS.items():
        if need in needs:
            fields.update(provide(state, ctx, draw, share_batches))
    return RuleInputs(draw.receivers, draw.others, groups=ctx.groups, **fields)
