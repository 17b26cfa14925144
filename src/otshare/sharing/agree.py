"""``agree``: a shared row counts iff it agrees with what the receiver has learnt from its own
data, judged by the receiver's own TD errors; per sample.

``w[p, b] = 1[|delta_shared[p, b]| <= quantile_q(|delta_own[p, :]|)]``, where ``delta_x`` is
the receiver's TD error ``Q(s, a) - y`` (its critic against the target it is trained towards,
the learner's ``td_errors``) on the rows of its own batch and of the shared batch, the shared
rows with the reward label of the run (the rows the share update would fit), measured after the
round's self update.

Why: a shared row whose reward or ending contradicts the receiver's own experience of the same
state and action (another task's goal, a trap that ends the receiver's episode unrewarded) has a
TD error far larger than the receiver's own rows have; a row that only shows the room's
dynamics has a TD error like theirs. The own batch's ``q``-quantile sets the scale of "like
theirs" as the receiver learns: early, when its own rows surprise it too, more shared rows
pass. A row that is new to the receiver passes as long as its surprise is within that scale.

Where it comes from: Conservative Data Sharing (Yu et al. 2021, :mod:`otshare.sharing.cds`)
keeps a shared row by comparing the receiver's Q on it with the quantile of its Q on its own
batch; ``agree`` compares the TD error instead, the quantity the share update changes. The
disagreement of a transition with a learnt model, measured by its TD error, is the signal of
prioritised replay (Schaul et al. 2016) turned the other way: here a large error marks a row
from another task's reward function, not a row worth replaying more.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from otshare import checks
from otshare.errors import UserError
from otshare.sharing.protocol import (
    RuleEntry,
    RuleInputs,
    ShareDecision,
    Stateless,
    no_distances,
)

__all__ = ["AGREE", "AgreeConfig", "agree_weight"]


@dataclasses.dataclass(frozen=True)
class AgreeConfig:
    """Options of the agree rule (TD-error agreement; docs/train.md)."""

    quantile: float = 0.9
    """q: a shared row counts iff the receiver's |TD error| on it is at most the q-quantile of its |TD errors| on its own batch."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        if not 0.0 <= self.quantile <= 1.0:
            raise UserError(f"agree quantile must be in [0, 1], got {self.quantile}")


def agree_weight(td_own: np.ndarray, td_shared: np.ndarray, quantile: float) -> np.ndarray:
    """Per-sample weights ``1[|td_shared[p, b]| <= quantile_q(|td_own[p]|)]`` (NumPy's linear
    quantile), float64 (P, B).

    >>> own = np.array([[0.0, 0.1, 0.2, 0.3, 0.4]])
    >>> agree_weight(own, np.array([[0.35, -0.4, 0.41, -1.0]]), 1.0)
    array([[1., 1., 0., 0.]])
    >>> agree_weight(own, np.array([[0.35, -0.4, 0.41, -1.0]]), 0.5)
    array([[0., 0., 0., 0.]])
    """
    own = np.abs(np.asarray(td_own, np.float64))
    threshold = np.quantile(own, quantile, axis=-1, keepdims=True)
    return (np.abs(np.asarray(td_shared, np.float64)) <= threshold).astype(np.float64)


def agree_rule(options: AgreeConfig | None) -> Stateless:
    quantile = (options or AgreeConfig()).quantile

    def decide(inputs: RuleInputs, rng: np.random.Generator) -> ShareDecision:
        weight = agree_weight(inputs.td_own, inputs.td_shared, quantile)
        return ShareDecision(weight, *no_distances(len(weight)))

    return Stateless(decide, frozenset({"td_errors"}))


AGREE = RuleEntry("agree", "per sample: 1 where the receiver's TD error on the shared row is "
                  "within its own batch's quantile (TD-error agreement)", make=agree_rule,
                  options_field="agree", colour="tab:olive")
