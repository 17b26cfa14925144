"""``none`` and ``full``: every shared sample counts 0 (the agents train alone) or 1 (as the
receiver's own). With weight 0 the trainer skips the share update: a zero-weight update would
change nothing (``otshare.agents.sac``)."""

from __future__ import annotations

import numpy as np

from otshare.sharing.protocol import RuleEntry, RuleInputs, ShareDecision, Stateless, no_distances

__all__ = ["FULL", "NONE", "constant_rule"]


def constant_rule(weight: float) -> Stateless:
    """The rule whose every pair gets ``weight``."""

    def decide(inputs: RuleInputs, rng: np.random.Generator) -> ShareDecision:
        k = len(inputs.receiver)
        return ShareDecision(np.full(k, weight), *no_distances(k))

    return Stateless(decide)


NONE = RuleEntry("none", "no sharing: each agent learns from its own task alone",
                 make=lambda options: constant_rule(0.0), constant_weight=0.0,
                 colour="tab:gray")
FULL = RuleEntry("full", "every shared sample counts as the receiver's own (weight 1)",
                 make=lambda options: constant_rule(1.0), constant_weight=1.0,
                 colour="tab:orange")
