"""The beyond-the-thesis section of the reproduction report: claims about sharing across tasks
that differ, judged on the comparisons of :mod:`otshare.experiments.beyond`.

The claims and their rules (fixed before the runs; docs/beyond.md). ``AUC`` is the mean
evaluation return over a whole run, per task and seed; differences carry 95% stratified bootstrap
CIs over seeds; the margin is :data:`~otshare.experiments.report.verdicts.MARGIN`.

1. *ot avoids negative transfer*: on every task, ``AUC(ot) - AUC(none)`` is not worse than
   ``-margin`` (``not_worse`` per task; all tasks combined: holds if all hold, does not hold if
   any does not).
2. *ot keeps the gain*: on every task where ``full`` beats ``none`` (``greater``), ``AUC(ot) -
   AUC(full)`` is not worse (``not_worse``). Inconclusive where ``full`` beats ``none`` nowhere.
3. *ot's weights recover the declared groups*: Spearman's rank correlation between ot's mean
   weight matrix and the oracle's (1 within a group, 0 across), one value per seed; holds if its
   CI lies above 0.5 (``above``). Only on suites with declared groups.
4. *ot against the baselines*: ``AUC(ot) - AUC(cds)`` and ``AUC(ot) - AUC(oracle)`` over the
   suite's tasks, ``not_worse``.
5. *what each reward label changes* (where they were run): ``relabel`` beats ``source``, and
   ``zero`` beats ``source``, for the rule they were run with (``greater`` on the AUC over tasks).

Verdicts read "holds", "does not hold" or "inconclusive"; they are not counted with the thesis's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from otshare.experiments import aggregate as agg
from otshare.experiments.beyond import EXPERIMENT, PLAN
from otshare.experiments.comparison import COMPARE_FILE
from otshare.experiments.report.common import N_BOOT, Doc, diff_ci
from otshare.experiments.report.compare import (
    ArmResults,
    build_compare_report,
    group_matrix,
    has_groups,
    load_arms,
    rank_correlation,
    weight_matrix,
)
from otshare.experiments.report.verdicts import (
    MARGIN,
    VERDICT_TEXTS,
    Claim,
    above,
    combine,
    greater,
    not_worse,
)
from otshare.train.progress import short_task

__all__ = ["WORDS", "beyond_claims", "section_beyond"]

WORDS = {"reproduced": "holds", "not reproduced": "does not hold", "inconclusive": "inconclusive"}
RECOVERY = 0.5
"""Rank correlation above which ot's weight matrix counts as recovering the declared groups."""


def beyond_claims(suite: str, tasks: list[str], group_ids: tuple[int, ...],
                  arms: dict[str, ArmResults]) -> list[Claim]:
    """The claims of this experiment that the arms of one suite can judge."""
    claims = []
    has = arms.keys()
    if {"ot", "none"} <= has:
        parts, worst = [], None
        for t, task in enumerate(tasks):
            d = diff_ci(arms["ot"].auc[:, t:t + 1], arms["none"].auc[:, t:t + 1])
            parts.append(not_worse(d))
            if worst is None or d.low < worst[1].low:
                worst = (task, d)
        lowest = f"ot - none, lowest task {short_task(worst[0], True)}: {worst[1].format()}"
        claims.append(Claim(suite, "ot avoids negative transfer: on no task worse than none",
                            "-", lowest, combine(parts),
                            f"every task: {VERDICT_TEXTS['not_worse']} (margin {MARGIN})"))
    if {"ot", "full", "none"} <= has:
        gains = [t for t in range(len(tasks)) if greater(
            diff_ci(arms["full"].auc[:, t:t + 1], arms["none"].auc[:, t:t + 1])) == "reproduced"]
        if gains:
            ds = [(tasks[t], diff_ci(arms["ot"].auc[:, t:t + 1], arms["full"].auc[:, t:t + 1]))
                  for t in gains]
            verdict = combine([not_worse(d) for _, d in ds])
            ours = "; ".join(f"{short_task(task, True)}: ot - full {d.format()}" for task, d in ds)
        else:
            verdict, ours = "inconclusive", "full beats none on no task"
        claims.append(Claim(suite, "ot keeps the gain: not worse than full where full beats none",
                            "-", ours, verdict,
                            f"tasks where full > none ({VERDICT_TEXTS['greater']}): {VERDICT_TEXTS['not_worse']}"))
    if "ot" in has and has_groups(group_ids):
        gm = group_matrix(group_ids)
        corr = np.array([rank_correlation(weight_matrix(r, tasks), gm) for r in arms["ot"].runs])
        corr = corr[np.isfinite(corr)]
        if corr.size:
            ci = agg.bootstrap_ci(corr, agg.mean, N_BOOT)
            claims.append(Claim(suite, "ot's weight matrix recovers the declared groups", "-",
                                f"Spearman with the oracle's matrix {ci.format()} "
                                f"(n={corr.size} seeds)", above(ci, RECOVERY),
                                f"{VERDICT_TEXTS['above']} (threshold {RECOVERY})"))
    for base in ("cds", "oracle"):
        if {"ot", base} <= has:
            d = diff_ci(arms["ot"].auc, arms[base].auc)
            claims.append(Claim(suite, f"ot is not worse than {base}", "-",
                                f"AUC ot - {base} {d.format()}", not_worse(d),
                                f"{VERDICT_TEXTS['not_worse']} (margin {MARGIN})"))
    for label in ("relabel", "zero"):
        for rule in ("full", "ot"):
            if {rule, f"{rule}+{label}"} <= has:
                d = diff_ci(arms[f"{rule}+{label}"].auc, arms[rule].auc)
                claims.append(Claim(suite, f"{label} labels beat source labels ({rule})", "-",
                                    f"AUC {rule}+{label} - {rule} {d.format()}", greater(d),
                                    f"{VERDICT_TEXTS['greater']} (margin {MARGIN})"))
    return claims


def section_beyond(doc: Doc, root: Path) -> list[Claim]:
    """Add the experiment's section (one compare report per suite, then the claims); return the
    claims (empty, and the section omitted, if the experiment was not run)."""
    import json

    from otshare.config import parse_groups

    base = Path(root) / EXPERIMENT
    dirs = [base / e.suite for e in PLAN if (base / e.suite / COMPARE_FILE).is_file()]
    if not dirs:
        return []
    doc.add("## Beyond the thesis: sharing across tasks that differ", "",
            "Each suite is a comparison of its own (`otshare report` rebuilds it); the claims and "
            "rules were fixed before the runs (docs/beyond.md).", "")
    claims, rows = [], []
    for d in dirs:
        build_compare_report(d)
        plan = json.loads((d / COMPARE_FILE).read_text())
        arms, _ = load_arms(d, plan.get("arms", []))
        tasks = plan.get("tasks", [])
        gids = parse_groups(tuple(plan.get("groups", ())), tuple(tasks))
        rel = d.relative_to(root).as_posix()
        for a in arms.values():
            rows.append((plan.get("suite"), a.name, len(a.runs),
                         agg.bootstrap_ci(a.auc, agg.mean, N_BOOT).format(),
                         agg.bootstrap_ci(a.final, agg.mean, N_BOOT).format()))
        doc.add(f"- [{plan.get('suite')}]({rel}/compare.md): {len(tasks)} tasks, "
                f"{plan['base']['total_steps'] // max(len(tasks), 1)} steps each, "
                f"groups {', '.join(plan.get('groups') or []) or 'none'}")
        claims += beyond_claims(plan.get("suite"), tasks, gids, arms)
    doc.add("")
    if rows:
        doc.table(("suite", "rule", "seeds", "AUC (whole run)", "final (last 20% of evals)"), rows,
                  "every rule on every suite: evaluation return, mean over tasks and seeds "
                  "[95% CI]")
    if claims:
        doc.table(("suite", "claim", "ours", "verdict", "rule"),
                  [(c.section, c.claim, c.ours, f"**{WORDS[c.verdict]}**", c.rule) for c in claims],
                  "claims beyond the thesis")
    return claims
