"""The verdicts of a comparison, from its arms' per-run AUCs alone: every pair's difference and
verdict, every sharing rule against training alone, and the protection table.

One pure function, :func:`judge`, so that a report of run folders
(:mod:`otshare.experiments.report.compare`) and a merge of stored comparisons
(scripts/merge_compare.py) reach the same verdicts from the same numbers. Each difference of
two arms is bootstrapped once, in the arms' order, and its reverse is its negation, so a
table that shows ``full - none`` and one that shows ``none - full`` give the same interval.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from otshare import checks
from otshare.config import config_from_dict
from otshare.experiments import aggregate as agg
from otshare.experiments.report.alone import (
    Alone,
    alone_of,
    matched_name,
    qualified,
    stronger_baseline,
)
from otshare.experiments.report.pairs import diff_or_point, pair_of
from otshare.experiments.report.verdicts import MIN_SEEDS, not_computed, protects

__all__ = ["Judgement", "Protection", "gaps_to_best", "judge", "protection_of", "rule_of",
           "sharing_updates_of", "worst_gap"]


def rule_of(name: str) -> str:
    """The rule of an arm's name: what comes before its label (``+``), its number of updates
    (``-Mx``) or a suffix a merge gave it (``@8``, ``-lite``).

    Examples
    --------
    >>> [rule_of(n) for n in ("ot", "ot+zero", "none-2x", "align@8", "none-lite")]
    ['ot', 'ot', 'none', 'align', 'none']
    """
    return re.split(r"[+@-]", name, maxsplit=1)[0]


def sharing_updates_of(plan: dict) -> int | None:
    """The updates a sharing round makes per agent in a stored plan's base config
    (``TrainConfig.sharing_updates``), the ``M`` of its matched baseline; None where the base
    cannot be read."""
    try:
        with checks.deferred():  # the shape of a round, not whether the budget would train
            return config_from_dict(plan.get("base", {})).sharing_updates
    except (ValueError, TypeError):
        return None


@dataclass(frozen=True)
class Protection:
    """The protection verdict of one rule: per task its AUC minus the baseline's (the stronger
    of ``none`` and the matched ``none-Mx``), the verdict of
    :func:`~otshare.experiments.report.verdicts.protects`, how many tasks are shown not hurt,
    and the rule's mean AUC minus ``full``'s with its pairwise verdict (None for ``full``
    itself or without a ``full`` arm)."""

    per_task: list[agg.CI]
    verdict: str
    tasks_shown_not_hurt: int | None  # None: not computed (too few seeds)
    gain_over_full: agg.CI | None
    gain_verdict: str | None

    def as_json(self) -> dict:
        return {"per_task": [d.__dict__ for d in self.per_task], "verdict": self.verdict,
                "tasks_shown_not_hurt": self.tasks_shown_not_hurt or 0,
                "gain_over_full": None if self.gain_over_full is None
                else self.gain_over_full.__dict__,
                "gain_verdict": self.gain_verdict}


def protection_of(name: str, auc: np.ndarray, none_auc: np.ndarray,
                  full_auc: np.ndarray | None, tasks: Sequence[str],
                  full_name: str = "full") -> Protection:
    """The :class:`Protection` of the arm ``name`` from per-run AUCs (runs x tasks): its own,
    the baseline's (``none_auc``: the stronger of ``none`` and the matched baseline) and
    ``full``'s (None for ``full`` itself or when there is none; the arm called ``full_name``);
    ``tasks`` names the columns."""
    seeds = min(len(auc), len(none_auc))
    enough = seeds >= MIN_SEEDS
    per_task = [diff_or_point(auc[:, t:t + 1], none_auc[:, t:t + 1], enough)
                for t in range(len(tasks))]
    verdict, shown = protects(per_task, tasks) if enough else (not_computed(seeds), None)
    gain, gain_verdict = ((None, None) if full_auc is None
                          else pair_of(auc, full_auc, name, full_name))
    return Protection(per_task, verdict, shown, gain, gain_verdict)


def gaps_to_best(means: Mapping[str, float],
                 diff: Callable[[str, str], agg.CI]) -> tuple[str, dict[str, agg.CI]]:
    """The best arm of a suite (the highest mean AUC, ``means``: arm -> mean AUC; the first of
    a tie) and every arm's mean AUC minus the best's with its CI (``diff(a, b)``: the CI of
    ``a - b``; the best's own gap is exactly 0). Every arm counts as a candidate for the best,
    the baselines ``none`` and ``none-Mx`` included: where as many own-data updates explain a
    sharing gain, the best of a suite is the matched baseline.

    >>> d = {("a", "b"): agg.CI(0.1, 0.0, 0.2)}
    >>> diff = lambda x, y: d.get((x, y)) or agg.CI(-d[y, x].estimate, -d[y, x].high,
    ...                                              -d[y, x].low)
    >>> best, gaps = gaps_to_best({"a": 0.9, "b": 0.8}, diff)
    >>> best, gaps["b"].format(1), gaps["a"].format(1)
    ('a', '-0.1 [-0.2, -0.0]', '0.0 [0.0, 0.0]')
    """
    best = max(means, key=lambda name: means[name])
    return best, {name: agg.CI(0.0, 0.0, 0.0) if name == best else diff(name, best)
                  for name in means}


def worst_gap(gaps: Mapping[str, agg.CI]) -> tuple[str, agg.CI]:
    """The suite (``gaps``: suite -> a rule's gap to that suite's best, over the suites the rule
    ran on) where a rule's gap to the best is largest (the lowest estimate), with that gap.

    >>> worst_gap({"swap": agg.CI(-0.03, -0.05, -0.01), "traps": agg.CI(0.0, 0.0, 0.0)})
    ('swap', CI(estimate=-0.03, low=-0.05, high=-0.01))
    """
    suite = min(gaps, key=lambda name: gaps[name].estimate)
    return suite, gaps[suite]


@dataclass(frozen=True)
class Judgement:
    """What :func:`judge` finds: ``pairs`` (``"x - y"`` -> (difference, verdict)), ``alone``
    (each sharing rule against training alone), the ``matched`` baseline's name (None without
    one; ``none`` itself where a sharing round makes no more updates than ``none``), the
    protection table's ``baseline`` (None without a ``none`` arm), ``protection`` (every arm
    but the two baselines), the ``best`` arm and every arm's gap to it (``to_best``,
    :func:`gaps_to_best`)."""

    pairs: dict[str, tuple[agg.CI, str]]
    alone: dict[str, Alone]
    matched: str | None
    baseline: str | None
    protection: dict[str, Protection]
    best: str | None = None
    to_best: dict[str, agg.CI] = dataclasses.field(default_factory=dict)


def _negated(ci: agg.CI) -> agg.CI:
    return agg.CI(-ci.estimate, -ci.high, -ci.low)


def judge(aucs: Mapping[str, np.ndarray], tasks: Sequence[str],
          updates: int | None = None) -> Judgement:
    """Every verdict of a comparison from its arms' per-run AUCs (``aucs``: arm name -> runs x
    tasks, in the report's order), the tasks' names (the protection table's columns) and the
    updates of a sharing round (``updates``, to pick the matched baseline ``none-Mx``; 1 makes
    ``none`` its own matched baseline)."""
    names = list(aucs)
    diffs, raw = {}, {}
    for x, y in itertools.combinations(names, 2):
        diffs[x, y], raw[x, y] = pair_of(aucs[x], aucs[y], x, y)

    def diff(a: str, b: str) -> agg.CI:
        return diffs[a, b] if (a, b) in diffs else _negated(diffs[b, a])

    has_none = "none" in aucs
    matched = "none" if updates == 1 and has_none else matched_name(names, updates)
    alone = {n: alone_of(n, aucs, matched, diff) for n in names
             if has_none and rule_of(n) != "none"}
    pairs = {f"{x} - {y}": (d, qualified(raw[x, y], x, y, alone, matched))
             for (x, y), d in diffs.items()}
    baseline = stronger_baseline(aucs, matched) if has_none else None
    full = "full" if "full" in aucs else next((n for n in names if rule_of(n) == "full"), None)
    protection = {}
    if baseline is not None:
        for n in names:
            if n in ("none", matched):
                continue
            other = None if full is None or n == full else aucs[full]
            protection[n] = protection_of(n, aucs[n], aucs[baseline], other, tasks,
                                          full or "full")
    best, to_best = (gaps_to_best({n: float(np.mean(a)) for n, a in aucs.items()}, diff)
                     if len(names) > 1 else (None, {}))
    return Judgement(pairs, alone, matched, baseline, protection, best, to_best)
