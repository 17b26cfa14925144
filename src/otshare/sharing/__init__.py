"""Sharing rules: how much an agent learns from a batch of another task's transitions.

A rule is a function ``rule(inputs, rng) -> ShareDecision`` on the :class:`RuleInputs` of the
``k`` (receiver, other task) pairs of a round (thesis Algorithm 6): the pairs themselves, the state
features of ``own`` and ``own_second`` (two batches of the receiver's own buffer) and
``shared`` (the other task's batch, the one shared), the receiver's Q-values on its own and on
the shared batch, and the run's declared task groups. A rule declares in ``needs`` what the
trainer must compute for it (:data:`~otshare.sharing.rules.NEEDS`); the rest is left empty. It
returns, per pair, the weight of every sample of the shared batch (shape (k,)) or of each sample
(shape (k, B)), and the distances it used (for logging; NaN where a rule uses none). The trainer
calls it once per round with all pairs, so a distance can share work across them.

* ``none``: weight 0, the agents train alone (the share update is skipped: a zero-weight update
  would change nothing, see ``otshare.agents.sac``).
* ``full``: weight 1, shared samples count as the agent's own.
* ``ot``: ``w = clip(D_self / D_share, 0, max_weight)`` with ``D_self = D(own, own_second)`` and
  ``D_share = D(own, shared)`` (Algorithm 6). ``D`` is selectable (``DISTANCES``). The clip at
  ``max_weight = 1`` by default keeps a shared batch from counting more than an own batch when,
  by sampling noise, the other task's batch is closer than the agent's second own batch;
  ``D_share = 0`` gives ``max_weight``.
* ``cds``: Conservative Data Sharing (Yu et al. 2021) in its online form: a shared ``(s, a)``
  counts (weight 1) iff the receiver's ``Q_1(s, a)`` is at least the ``q``-quantile of its
  ``Q_1`` on its own batch, else 0; per sample.
* ``oracle``: weight 1 between tasks of the same declared group, 0 across (needs groups).
* ``align``: gradient alignment (after PCGrad's conflict test, Yu et al. 2020):
  ``w = clip(cos(g_own, g_shared) / max(cos(g_own, g_second), floor), 0, max_weight)`` with
  ``g_x`` the receiver's critic-loss gradient on batch ``x`` (its own batch, a second own batch,
  the shared batch with the run's reward label): the analogue of Algorithm 6's
  ``D_self / D_share`` in the receiver's gradient space, 0 for a batch that would pull its
  critic at right angles to or against its own data. Per batch.

What reward the receiver learns from on a shared transition (the other task's, zero, or its own
reward function's) is a separate stage, :mod:`otshare.sharing.labels`, composable with every rule.

A new rule is a new function added to ``RULES``; the training loop calls whatever ``make_rule``
returns and never branches on the rule's name.
"""

from otshare.sharing.rules import (
    DISTANCES,
    NEEDS,
    RECOMMENDED,
    RULES,
    AlignConfig,
    CDSConfig,
    OTConfig,
    RuleInputs,
    ShareDecision,
    SharingConfig,
    SharingRule,
    make_rule,
    rule_inputs,
)

__all__ = ["DISTANCES", "NEEDS", "RECOMMENDED", "RULES", "AlignConfig", "CDSConfig", "RuleInputs",
           "ShareDecision",
           "OTConfig", "SharingConfig", "SharingRule", "make_rule", "rule_inputs"]
