"""``oracle``: weight 1 between tasks of the same declared group, 0 across; it needs groups
(``--groups`` or a suite that declares them)."""

from __future__ import annotations

import numpy as np

from otshare.errors import UserError
from otshare.sharing.protocol import (
    FusedRule,
    RuleEntry,
    RuleInputs,
    ShareDecision,
    Stateless,
    no_distances,
    no_distances_jax,
)

__all__ = ["ORACLE", "oracle_weight", "oracle_weight_jax"]


def oracle_weight(inputs: RuleInputs, rng: np.random.Generator) -> ShareDecision:
    """1 where the receiver's and the other task's declared groups are equal, else 0."""
    groups = np.asarray(inputs.groups)
    same = groups[inputs.receiver] == groups[inputs.other]
    return ShareDecision(same.astype(np.float64), *no_distances(len(same)))


def oracle_weight_jax(inputs: RuleInputs, key) -> ShareDecision:
    """:func:`oracle_weight` in JAX: float32 (P,), 1 within a group, 0 across."""
    import jax.numpy as jnp

    groups = jnp.asarray(inputs.groups)
    within = groups[inputs.receiver] == groups[inputs.other]
    return ShareDecision(within.astype(jnp.float32), *no_distances_jax(within.shape[0]))


def check_groups(config) -> None:
    """The oracle rule needs declared groups."""
    if not config.groups:
        raise UserError(
            "the oracle rule needs declared groups: give --groups (e.g. --groups 0+1 2+3) "
            "or a --suite that declares them")


ORACLE = RuleEntry("oracle", "weight 1 within a declared task group, 0 across (needs --groups)",
                   make=lambda options: Stateless(oracle_weight), check=check_groups,
                   colour="tab:purple", fused=lambda options: FusedRule(oracle_weight_jax))
