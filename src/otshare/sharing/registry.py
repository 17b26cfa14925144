"""The registry of sharing rules: one :class:`~otshare.sharing.protocol.RuleEntry` per rule.

Everything that names rules reads this: the config's checks, the command line's help, the
trainer (:func:`rule_of`) and the reports (constant weights, colours). A new rule is one module
holding its options, its state and its decision, plus one line in :data:`RULES`.
"""

from __future__ import annotations

from otshare.errors import UserError
from otshare.sharing import agree, align, cds, constant, oracle, ot
from otshare.sharing.protocol import NEEDS, Rule, RuleEntry

__all__ = ["CONSTANT_WEIGHT_RULES", "RECOMMENDED", "RULES", "check_rule", "make_rule",
           "rule_entry", "rule_of", "rules_help"]

RULES: dict[str, RuleEntry] = {
    entry.name: entry
    for entry in (
        constant.NONE,
        constant.FULL,
        ot.OT,
        cds.CDS,
        oracle.ORACLE,
        align.ALIGN,
        agree.AGREE,
    )
}

RECOMMENDED = "full"
"""The rule ``otshare train`` uses when none is given: the one the project's comparisons
recommend (docs/compare.md, "Which rule to use"). The thesis presets and ``otshare reproduce``
keep the thesis's ``ot``."""

CONSTANT_WEIGHT_RULES: tuple[str, ...] = tuple(
    name for name, entry in RULES.items() if entry.constant_weight is not None)
"""The rules whose weight never changes (the reports draw no weight figure for them)."""


def rule_entry(name: str) -> RuleEntry:
    """The registry entry of rule ``name``; :class:`UserError` listing the rules if unknown."""
    if name not in RULES:
        raise UserError(f"sharing rule must be one of {', '.join(RULES)}; got {name!r}")
    return RULES[name]


def make_rule(name: str, options=None) -> Rule:
    """The rule called ``name``, made with ``options`` (its options dataclass; None: its
    defaults). :class:`UserError` if the rule declares needs outside :data:`NEEDS`."""
    rule = rule_entry(name).make(options)
    unknown = set(getattr(rule, "needs", ())) - NEEDS
    if not hasattr(rule, "needs") or unknown:
        raise UserError(f"rule {name!r} must declare needs, a subset of {sorted(NEEDS)}")
    return rule


def rule_of(config) -> Rule:
    """The rule a :class:`~otshare.config.TrainConfig` trains with, with its options."""
    entry = rule_entry(config.sharing)
    return make_rule(entry.name, entry.options(config))


def check_rule(config) -> None:
    """What the config's rule requires of it (``RuleEntry.check``)."""
    entry = rule_entry(config.sharing)
    if entry.check is not None:
        entry.check(config)


def rules_help() -> str:
    """``name: summary`` of every rule, for the command line's help."""
    return "; ".join(f"{name}: {entry.summary}" for name, entry in RULES.items())
