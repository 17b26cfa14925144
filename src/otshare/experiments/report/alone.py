"""Sharing judged against training alone: ``none``, and ``none`` with as many own-data updates.

A round of a sharing rule updates each receiver once on its own batch and once more per shared
batch, so it makes ``1 + partners`` times the updates of ``none``. The matched baseline
``none-Mx`` (:func:`otshare.experiments.comparison.matched_arm`) makes as many updates on its
own data. A rule *helps* only if it beats both (:func:`~otshare.experiments.report.verdicts.
against_alone`); a rule that beats ``none`` alone may owe its gain to the updates. The
*stronger* baseline (the higher mean AUC of the two) is the reference of the protection table.

Pure functions of per-run AUCs (runs x tasks), so merged comparisons (scripts/merge_compare.py)
get the report's own verdicts.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from otshare.experiments import aggregate as agg
from otshare.experiments.report.pairs import cell
from otshare.experiments.report.verdicts import (
    ALONE_TEXT,
    MARGIN,
    MIN_SEEDS,
    against_alone,
    compare_pair,
    not_computed,
)

__all__ = ["Alone", "alone_of", "alone_table", "matched_name", "qualified", "stronger_baseline"]


def _times(name: str) -> int | None:
    """``M`` of an arm named ``none-Mx``, else None."""
    from otshare.experiments.comparison import matched_times

    try:
        return matched_times(name)
    except ValueError:
        return None


def matched_name(names: Sequence[str], updates: int | None = None) -> str | None:
    """The matched baseline among arm ``names``: the ``none-Mx`` with ``M == updates`` (a
    sharing round's updates, ``1 + partners``) where given and present, else the first
    ``none-Mx``; None if there is none.

    >>> matched_name(["none", "none-3x", "none-2x", "full"], updates=2)
    'none-2x'
    >>> matched_name(["none", "full"]) is None
    True
    """
    candidates = [n for n in names if _times(n) is not None]
    exact = [n for n in candidates if _times(n) == updates]
    return (exact or candidates or [None])[0]


def stronger_baseline(aucs: Mapping[str, np.ndarray], matched: str | None) -> str:
    """``none``, or the matched baseline where its mean AUC is higher than ``none``'s."""
    if matched not in (None, "none") and matched in aucs and (
            aucs[matched].mean() > aucs["none"].mean()):
        return matched
    return "none"


@dataclass(frozen=True)
class Alone:
    """A sharing rule against training alone: its mean AUC minus ``none``'s and minus the
    matched baseline's (None without one), the stronger baseline's name, and the verdict."""

    vs_none: agg.CI
    vs_matched: agg.CI | None
    stronger: str
    verdict: str

    def as_json(self) -> dict:
        return {"vs_none": self.vs_none.__dict__,
                "vs_matched": None if self.vs_matched is None else self.vs_matched.__dict__,
                "stronger_baseline": self.stronger, "verdict": self.verdict}


def alone_of(name: str, aucs: Mapping[str, np.ndarray], matched: str | None,
             diff: Callable[[str, str], agg.CI], margin: float = MARGIN) -> Alone:
    """The :class:`Alone` of the sharing rule ``name`` from the arms' per-run AUCs (``aucs``,
    runs x tasks each, ``none`` among them), the matched baseline's name (None without one)
    and ``diff(a, b)``, the CI of arm ``a``'s mean AUC minus arm ``b``'s (the report's pairwise
    differences, so both tables give one interval per pair)."""
    other = aucs.get(matched) if matched is not None else None
    seeds = min(len(aucs[name]), len(aucs["none"]),
                len(other) if other is not None else len(aucs["none"]))
    vs_none = diff(name, "none")
    vs_matched = None if other is None else diff(name, matched)
    stronger = stronger_baseline(aucs, matched)
    verdict = (against_alone(vs_none, vs_matched, stronger != "none", margin)
               if seeds >= MIN_SEEDS else not_computed(seeds))
    return Alone(vs_none, vs_matched, stronger, verdict)


def qualified(verdict: str, x: str, y: str, alone: Mapping[str, Alone],
              matched: str | None) -> str:
    """The pairwise verdict of ``x`` and ``y`` as the report prints it: where it says that a
    sharing rule beats ``none`` but the rule does not beat the matched baseline too, it says so,
    so that no "R > none" stands for a gain that as many own-data updates give as well.

    >>> up, flat = agg.CI(0.1, 0.05, 0.2), agg.CI(0.01, -0.03, 0.05)
    >>> a = {"full": Alone(up, flat, "none-2x", "gains only by its extra updates")}
    >>> qualified("full > none", "none", "full", a, "none-2x")
    'full > none, not beyond as many own-data updates (full - none-2x: inconclusive)'
    >>> qualified("full > none", "none", "full", {"full": Alone(up, up, "none", "helps")}, "none-2x")
    'full > none'
    """
    rule = y if x == "none" else x if y == "none" else None
    if rule is None or rule not in alone or verdict != f"{rule} > none":
        return verdict
    a = alone[rule]
    if a.stronger == "none" or a.vs_matched is None or a.vs_matched.low > 0:
        return verdict  # beaten is the stronger baseline (none), or both are
    return (f"{verdict}, not beyond as many own-data updates ({rule} - {matched}: "
            f"{compare_pair(a.vs_matched, rule, matched)})")


def alone_table(alone: Mapping[str, Alone], matched: str | None) -> tuple[list, list, str]:
    """The report's table of the sharing rules against training alone: header, rows, caption."""
    if matched == "none":  # a sharing round makes no more updates than none: one baseline
        header = ["rule", "AUC - none [95% CI]", "verdict"]
        rows = [[name, cell(a.vs_none), a.verdict] for name, a in alone.items()]
        which = ("a sharing round makes as many updates as none's here (--share-update mixed), "
                 "so none is the matched baseline")
    else:
        header = ["rule", "AUC - none [95% CI]",
                  f"AUC - {matched or 'matched none'} [95% CI]", "stronger baseline", "verdict"]
        rows = [[name, cell(a.vs_none), "not run" if a.vs_matched is None else cell(a.vs_matched),
                 a.stronger, a.verdict] for name, a in alone.items()]
        which = (f"{matched} is none with as many own-data updates per round as a sharing round "
                 "makes" if matched else "no matched baseline was run (compare runs it unless "
                 "--no-matched): a gain over none may be the sharing rounds' extra updates")
    return header, rows, f"sharing against training alone: {ALONE_TEXT} (margin {MARGIN}); {which}"
