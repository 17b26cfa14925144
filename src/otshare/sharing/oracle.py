"""``oracle``: weight 1 between tasks of the same declared group, 0 across; it needs groups
(``--groups`` or a suite that declares them)."""

from __future__ import annotations

import numpy as np

from otshare.errors import UserError
from otshare.sharing.protocol import RuleEntry, RuleInputs, ShareDecision, Stateless, no_distances

__all__ = ["ORACLE", "oracle_weight"]


def oracle_weight(inputs: RuleInputs, rng: np.random.Generator) -> ShareDecision:
    """1 where the receiver's and the other task's declared groups are equal, else 0."""
    groups = np.asarray(inputs.groups)
    same = groups[inputs.receiver] == groups[inputs.other]
    return ShareDecision(same.astype(np.float64), *no_distances(len(same)))


def check_groups(config) -> None:
    """The oracle rule needs declared groups."""
    if not config.groups:
        raise UserError(
            "the oracle rule needs declared groups: give --groups (e.g. --groups 0+1 2+3) "
            "or a --suite that declares them")


ORACLE = RuleEntry("oracle", "weight 1 within a declared task group, 0 across (needs --groups)",
                   make=lambda options: Stateless(oracle_weight), check=check_groups,
                   colour="tab:purple")
