"""Sharing rules: how much an agent learns from a batch of another task's transitions.

A rule is a function ``rule(anchor, positive, negative, rng) -> ShareDecision`` on state features
of three batches for each of ``k`` (receiver, other task) pairs, arrays of shape (k, B, F) (thesis
Algorithm 6): ``anchor`` and ``positive`` from the receiving agent's own buffer, ``negative`` from
the other task's buffer. It returns, per pair, the weight applied to every sample of the shared
batch, and the distances it used (for logging; NaN where a rule uses none). The trainer calls it
once per round with all pairs, so a distance can share work across them.

* ``none``: weight 0, the agents train alone (the share update is skipped: a zero-weight update
  would change nothing, see ``otshare.agents.sac``).
* ``full``: weight 1, shared samples count as the agent's own.
* ``ot``: ``w = clip(D_self / D_share, 0, max_weight)`` with ``D_self = D(anchor, positive)`` and
  ``D_share = D(anchor, negative)`` (Algorithm 6). ``D`` is selectable (``DISTANCES``). The clip at
  ``max_weight = 1`` by default keeps a shared batch from counting more than an own batch when,
  by sampling noise, the other task's batch is closer than the agent's second own batch;
  ``D_share = 0`` gives ``max_weight``.

A new rule is a new function added to ``RULES``; the training loop calls whatever ``make_rule``
returns and never branches on the rule's name.
"""

from otshare.sharing.rules import (
    DISTANCES,
    RULES,
    ShareDecision,
    SharingConfig,
    SharingRule,
    make_rule,
)

__all__ = ["DISTANCES", "RULES", "ShareDecision", "SharingConfig", "SharingRule", "make_rule"]
