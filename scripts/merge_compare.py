"""Verdicts between the arms of two comparisons of the same plan, from their compare.json alone.

When a comparison's rules were run in two invocations whose run folders are not both at hand
(e.g. ``none,full,ot`` in one session, ``cds`` later into another ``--out``), ``otshare report``
cannot rebuild one report: it reads the runs. The per-run AUCs are in each ``compare.json``
(``results.arms.<arm>.auc_per_run``, runs x tasks), and the verdicts need nothing else. This
script checks that both plans are the same comparison (tasks, groups, seeds, every train
setting but the rule) and prints, for the merged arms, the tables of compare.md that depend only
on the AUCs: each arm's AUC, the pairwise verdicts and the protection table, computed with the
report's own functions (the same bootstrap, seed and margin), and writes them as JSON.

    python scripts/merge_compare.py A/compare.json B/compare.json --out merged.json

Two plans that differ on purpose in one setting (e.g. two learners on one suite) can be set side
by side with ``--allow base.sac.entropy_backup --suffix=-lite``: the listed settings may differ,
and the arms of the second plan (and any later one) are renamed with the suffix, so ``none`` of
one and ``none-lite`` of the other get a pairwise verdict. The protection table is then taken
against the first plan's ``none`` and ``full``. With three or more plans, ``--suffix`` given
once per later plan renames each plan's arms with its own (``--suffix= --suffix=@8``: the
second plan's arms keep their names, the third's end in ``@8``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from otshare.experiments import aggregate as agg
from otshare.experiments.report.common import N_BOOT
from otshare.experiments.report.field import improvement_rows
from otshare.experiments.report.judge import judge, sharing_updates_of
from otshare.experiments.report.verdicts import MARGIN, MIN_SEEDS
from otshare.train.progress import short_task

IGNORED = {"align", "cds", "ot"}
"""Settings of a plan's base config that only their own rule reads: each arm is one rule, so a
difference there does not make two plans different comparisons."""


def _load(path: Path) -> dict:
    try:
        plan = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        sys.exit(f"error: {path} cannot be read ({err}); give the compare.json of a comparison")
    if not plan.get("results", {}).get("arms"):
        sys.exit(f"error: {path} has no results; run `otshare report` on its folder first")
    return plan


def same_plan(a: dict, b: dict) -> list[str]:
    """The settings in which plans ``a`` and ``b`` differ: tasks, groups, seeds and every train
    setting but each run's own (:data:`otshare.experiments.comparison.PER_RUN`) and
    :data:`IGNORED`."""
    from otshare.config import TrainConfig, config_json
    from otshare.experiments.comparison import PER_RUN, setting_differences

    diffs = [k for k in ("tasks", "groups", "seeds") if a.get(k) != b.get(k)]
    skip = IGNORED | set(PER_RUN)
    ba, bb = ({k: v for k, v in p.get("base", {}).items() if k not in skip} for p in (a, b))
    return diffs + setting_differences(ba, bb, config_json(TrainConfig()), "base.")


def merged_verdicts(aucs: dict[str, np.ndarray], tasks: list[str],
                    updates: int | None = None) -> dict:
    """Each arm's mean and IQM AUC [CI], every pair's difference, verdict and probability of
    improvement, and the report's own verdicts (:func:`~otshare.experiments.report.judge.judge`:
    every sharing rule against training alone, the stronger baseline, the protection table),
    from ``aucs``: arm -> (seeds, tasks), the tasks named by ``tasks``; ``updates`` is a sharing
    round's updates in the first plan (which ``none-Mx`` is the matched baseline)."""
    verdicts = judge(aucs, tasks, updates)
    out: dict = {"arms": {}, "iqm": {}}
    for name, a in aucs.items():
        out["arms"][name] = agg.bootstrap_ci(a, agg.mean, N_BOOT).__dict__
        out["iqm"][name] = agg.bootstrap_ci(a, agg.iqm, N_BOOT).__dict__
    out["pairs"] = {pair: {"ci": d.__dict__, "verdict": v}
                    for pair, (d, v) in verdicts.pairs.items()}
    _, out["improvement"] = improvement_rows(aucs)
    out["alone"] = {n: a.as_json() for n, a in verdicts.alone.items()}
    out["matched"] = verdicts.matched
    if verdicts.baseline is not None:
        out["baseline"] = verdicts.baseline
    out["protection"] = {n: p.as_json() for n, p in verdicts.protection.items()}
    out["best"] = verdicts.best
    out["to_best"] = {n: gap.__dict__ for n, gap in verdicts.to_best.items()}
    return out


def _ci(d: dict) -> str:
    return agg.CI(d["estimate"], d["low"], d["high"]).format()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("plans", nargs="+", type=Path, help="compare.json files of one plan")
    p.add_argument("--out", type=Path, help="write the merged numbers here (JSON)")
    p.add_argument("--allow", action="append", default=[], metavar="SETTING",
                   help="a setting (as the error names it, e.g. base.sac.entropy_backup) the "
                        "plans may differ in; repeatable")
    p.add_argument("--suffix", action="append", default=[],
                   help="appended to the arm names of every plan after the first; given once "
                        "per later plan, each plan's own")
    args = p.parse_args(argv)
    plans = [_load(f) for f in args.plans]
    later = len(plans) - 1
    if len(args.suffix) not in (0, 1, later):
        sys.exit(f"error: {len(args.suffix)} --suffix values for {later} later plans: give one "
                 f"for all of them or one per plan")
    suffixes = [""] + (args.suffix * later if len(args.suffix) == 1 else
                       args.suffix or [""] * later)
    allowed: set[str] = set()
    for f, other in zip(args.plans[1:], plans[1:]):
        diffs = same_plan(plans[0], other)
        allowed |= set(diffs) & set(args.allow)
        diffs = [d for d in diffs if d not in args.allow]
        if diffs:
            sys.exit(f"error: {f} is not the same comparison as {args.plans[0]}: they differ in "
                     + ", ".join(diffs) + " (--allow SETTING if that difference is the point)")
    aucs: dict[str, np.ndarray] = {}
    for k, (f, plan) in enumerate(zip(args.plans, plans)):
        for arm_name, arm in plan["results"]["arms"].items():
            name = arm_name + suffixes[k]
            if name in aucs:
                sys.exit(f"error: arm {name} is in more than one of the plans ({f})")
            a = np.asarray(arm["auc_per_run"], dtype=float)
            if a.shape[0] < MIN_SEEDS:
                sys.exit(f"error: arm {name} in {f} has {a.shape[0]} seeds; verdicts need "
                         f"at least {MIN_SEEDS}")
            aucs[name] = a
    tasks = [short_task(t, True) for t in plans[0]["tasks"]]
    res = merged_verdicts(aucs, tasks, sharing_updates_of(plans[0]))
    print("| rule | seeds | AUC (mean over tasks) [95% CI] | AUC, IQM [95% CI] |\n"
          "|---|---|---|---|")
    for name, ci in res["arms"].items():
        print(f"| {name} | {aucs[name].shape[0]} | {_ci(ci)} | {_ci(res['iqm'][name])} |")
    print(f"\n| pair | AUC difference [95% CI] | verdict (margin {MARGIN}) | P(A > B) [95% CI] "
          "|\n|---|---|---|---|")
    for pair, v in res["pairs"].items():
        print(f"| {pair} | {_ci(v['ci'])} | {v['verdict']} | {_ci(res['improvement'][pair])} |")
    if res["alone"]:
        matched = res["matched"] or "matched none (not run)"
        print(f"\n| rule | AUC - none | AUC - {matched} | stronger baseline | verdict |\n"
              "|---|---|---|---|---|")
        for name, v in res["alone"].items():
            vs = "not run" if v["vs_matched"] is None else _ci(v["vs_matched"])
            print(f"| {name} | {_ci(v['vs_none'])} | {vs} | {v['stronger_baseline']} | "
                  f"{v['verdict']} |")
    if res["protection"]:
        base = res["baseline"]
        print("\n| rule | " + " | ".join(f"{t} - {base}" for t in tasks)
              + " | protection | shown not hurt | AUC - full's |\n|"
              + "---|" * (len(tasks) + 4))
        for name, v in res["protection"].items():
            g = v["gain_over_full"]
            gain = "-" if g is None else f"{_ci(g)}: {v['gain_verdict']}"
            print(f"| {name} | " + " | ".join(_ci(d) for d in v["per_task"])
                  + f" | {v['verdict']} | {v['tasks_shown_not_hurt']} of {len(tasks)} | {gain} |")
    if res["best"] is not None:
        print(f"\n| rule | AUC - {res['best']}'s (the best arm) [95% CI] |\n|---|---|")
        for name, gap in res["to_best"].items():
            print(f"| {name} | {_ci(gap)} |")
    if args.out:
        args.out.write_text(json.dumps({"plans": [str(f) for f in args.plans], "tasks":
                                        plans[0]["tasks"], "differences": sorted(allowed),
                                        "suffixes": suffixes, **res}, indent=1) + "\n")
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
