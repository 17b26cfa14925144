"""Sharing rules: how much an agent learns from a batch of another task's transitions.

A rule decides, once per update round for the ``k`` (receiver, other task) pairs of that round
(thesis Algorithm 6), the weight of every sample of the other task's batch (the *shared* batch)
in the receiver's share update, from the :class:`RuleInputs` it declares it needs: the state
features of two batches of the receiver's own buffer and of the shared batch, the receiver's
Q-values on its own and on the shared batch, the alignment of its critic gradients, its TD
errors on its own and on the shared rows, the run's declared task groups. The protocol (:mod:`otshare.sharing.protocol`): a rule has ``needs``,
``init_state(n_tasks)``, ``needs_now(state, receivers, others)`` and is called as
``rule(inputs, state, rng) -> (ShareDecision, state)``. A rule's entry may also give its
decision as a pure JAX function (``RuleEntry.fused``, a :class:`FusedRule`).

One module per rule, each holding its options and its state:

* ``none``, ``full`` (:mod:`~otshare.sharing.constant`): weight 0 (the agents train alone) or 1;
* ``ot`` (:mod:`~otshare.sharing.ot`): ``w = clip(D_self / D_share, 0, max_weight)``, thesis
  Algorithm 6, with an optional normalisation by the receiver's best partner;
* ``cds`` (:mod:`~otshare.sharing.cds`): Conservative Data Sharing, per sample;
* ``oracle`` (:mod:`~otshare.sharing.oracle`): 1 within a declared task group, 0 across;
* ``align`` (:mod:`~otshare.sharing.align`): critic-gradient alignment;
* ``agree`` (:mod:`~otshare.sharing.agree`): per sample, the receiver's TD error on the shared
  row against its own batch's.

:mod:`otshare.sharing.registry` lists them (:data:`RULES`); the trainer, the config checks, the
command line's help and the reports read it and never name a rule. What reward the receiver
learns from on a shared transition (the other task's, zero, or its own reward function's) is a
separate stage, :mod:`otshare.sharing.labels`, composable with every rule.
"""

from otshare.sharing.agree import AgreeConfig
from otshare.sharing.align import AlignConfig
from otshare.sharing.cds import CDSConfig
from otshare.sharing.ot import DISTANCES, OTConfig
from otshare.sharing.protocol import (
    NEEDS,
    FusedRule,
    Rule,
    RuleEntry,
    RuleInputs,
    ShareDecision,
    Stateless,
    decide,
    rule_inputs,
)
from otshare.sharing.registry import (
    CONSTANT_WEIGHT_RULES,
    RECOMMENDED,
    RULES,
    check_rule,
    make_rule,
    rule_of,
)

__all__ = ["CONSTANT_WEIGHT_RULES", "DISTANCES", "NEEDS", "RECOMMENDED", "RULES", "AgreeConfig",
           "AlignConfig", "CDSConfig", "FusedRule", "OTConfig", "Rule", "RuleEntry", "RuleInputs",
           "ShareDecision", "Stateless", "check_rule", "decide", "make_rule", "rule_inputs",
           "rule_of"]
