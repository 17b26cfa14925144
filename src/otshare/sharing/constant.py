"""``none`` and ``full``: every shared sample counts 0 (the agents train alone) or 1 (as the
receiver's own). With weight 0 the trainer skips the share update: a zero-weight update would
change nothing (``otshare.agents.sac``)."""

from __future__ import annotations

import numpy as np

from otshare.sharing.protocol import (
    FusedRule,
    RuleEntry,
    RuleInputs,
    ShareDecision,
    Stateless,
    no_distances,
    no_distances_jax,
)

__all__ = ["FULL", "NONE", "constant_fused", "constant_rule"]


def constant_rule(weight: float) -> Stateless:
    """The rule whose every pair gets ``weight``."""

    def decide(inputs: RuleInputs, rng: np.random.Generator) -> ShareDecision:
        k = len(inputs.receiver)
        return ShareDecision(np.full(k, weight), *no_distances(k))

    return Stateless(decide)


def constant_fused(weight: float) -> FusedRule:
    """:func:`constant_rule` as a JAX function: ``weight`` for every pair, float32 (P,)."""

    def decide(inputs: RuleInputs, key) -> ShareDecision:
        import jax.numpy as jnp

        k = inputs.receiver.shape[0]
        return ShareDecision(jnp.full(k, weight, jnp.float32), *no_distances_jax(k))

    return FusedRule(decide)


NONE = RuleEntry("none", "no sharing: each agent learns from its own task alone",
                 make=lambda options: constant_rule(0.0), constant_weight=0.0,
                 colour="tab:gray", fused=lambda options: constant_fused(0.0))
FULL = RuleEntry("full", "every shared sample counts as the receiver's own (weight 1)",
                 make=lambda options: constant_rule(1.0), constant_weight=1.0,
                 colour="tab:orange", fused=lambda options: constant_fused(1.0))
