"""A moonshot across suites, judged from their merged verdicts (scripts/merge_compare.py).

Each suite is given as ``NAME=merged.json`` (the ``--out`` of merge_compare.py; one plan is
enough, ``merge_compare.py A/compare.json --out A/merged.json``). For every rule and suite it
prints the protection table's own verdict (``protects``: every task shown not hurt; ``hurts
...``; or ``no task shown hurt``), with how many tasks were shown not hurt, and the rule's mean
AUC minus the best of the baselines' and ``full``'s: ``none``, the matched ``none-Mx`` where the
suite has it, and ``full`` (point estimates, as docs/protection.md states the target). A rule
meets the moonshot on a suite if it hurts no task there and that gap is at least -0.02 (the
target as it was set: "hurts no task", which is weaker than "protects"); it meets the moonshot
if it does so on every suite given, misses it if it fails on any, and is open where it was not
run on some suite but failed nowhere. The baselines hurt nothing by definition (their
difference with themselves is 0).

It also prints the verdict of a rule across suites: per suite, its mean AUC minus that of the
suite's best arm (the highest mean AUC, the baselines included) with the 95% CI of that
difference (the merged pairwise intervals), and the worst such gap over the suites it ran on.

    python scripts/protection_summary.py families=F/merged.json swap=S/merged.json --out s.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from otshare.experiments import aggregate as agg
from otshare.experiments.report.judge import gaps_to_best, worst_gap
from otshare.experiments.report.verdicts import MARGIN, NOT_SHOWN_HURT


def suite_cells(merged: dict, margin: float = MARGIN) -> dict[str, dict]:
    """Per rule of one suite's merged verdicts: ``verdict``, ``protects`` (every task shown not
    hurt), ``hurts_none`` (no task shown hurt), ``shown`` (tasks shown not hurt) and ``tasks``,
    ``auc``, ``gap`` (AUC minus the best of ``none``, the matched baseline and ``full``) and
    ``meets`` (hurts no task and ``gap >= -margin``)."""
    from otshare.experiments.report.alone import matched_name

    arms = {name: ci["estimate"] for name, ci in merged["arms"].items()}
    if "none" not in arms:
        raise ValueError("a suite's merged verdicts need a none arm (the protection baseline)")
    matched = merged.get("matched") or matched_name(list(arms))
    baselines = [b for b in ("none", matched) if b in arms]
    best = max(arms[b] for b in baselines + (["full"] if "full" in arms else []))
    n_tasks = len(merged["tasks"])
    out = {}
    for name, auc in arms.items():
        if name in baselines:
            verdict, shown = "baseline", n_tasks
        else:
            p = merged["protection"][name]
            verdict, shown = p["verdict"], p["tasks_shown_not_hurt"]
        # a verdict that was not computed (too few seeds) shows nothing: it meets nothing
        hurts_none = verdict == "baseline" or verdict.startswith(("protects", NOT_SHOWN_HURT))
        gap = auc - best
        out[name] = {"verdict": verdict, "protects": verdict.startswith("protects"),
                     "hurts_none": hurts_none, "shown": shown, "tasks": n_tasks, "auc": auc,
                     "gap": gap, "meets": hurts_none and gap >= -margin}
    return out


def suite_gaps(merged: dict) -> tuple[str, dict[str, agg.CI]]:
    """One suite's best arm and every arm's mean AUC minus the best's with its CI, from the
    merged pairwise differences (``"x - y"``; a merged file without pairs gives the point
    estimates with NaN bounds)."""
    means = {name: ci["estimate"] for name, ci in merged["arms"].items()}
    pairs = merged.get("pairs", {})

    def diff(a: str, b: str) -> agg.CI:
        if f"{a} - {b}" in pairs:
            return agg.CI(**pairs[f"{a} - {b}"]["ci"])
        if f"{b} - {a}" in pairs:
            d = agg.CI(**pairs[f"{b} - {a}"]["ci"])
            return agg.CI(0.0 - d.estimate, 0.0 - d.high, 0.0 - d.low)  # no "-0.000"
        return agg.CI(means[a] - means[b], float("nan"), float("nan"))

    return gaps_to_best(means, diff)


def worst_gaps(gaps: dict[str, dict[str, agg.CI]]) -> dict[str, dict]:
    """Per rule over the suites (suite -> rule -> gap to the suite's best): the suite of its
    worst gap and that gap, and the suites it was not run on.

    >>> g = {"s": {"r": agg.CI(-0.02, -0.04, 0.0)}, "t": {"r": agg.CI(0.0, 0.0, 0.0),
    ...                                                   "q": agg.CI(-0.1, -0.2, 0.0)}}
    >>> w = worst_gaps(g)
    >>> w["r"]["suite"], w["r"]["gap"]["estimate"], w["q"]["not_run"]
    ('s', -0.02, ['s'])
    """
    rules = list(dict.fromkeys(r for suite in gaps.values() for r in suite))
    out = {}
    for rule in rules:
        mine = {s: g[rule] for s, g in gaps.items() if rule in g}
        suite, gap = worst_gap(mine)
        out[rule] = {"suite": suite, "gap": gap.__dict__,
                     "not_run": [s for s in gaps if s not in mine]}
    return out


def moonshot(cells: dict[str, dict[str, dict]]) -> dict[str, str]:
    """Per rule over the suites (suite -> rule -> cell): ``met`` if it meets the moonshot on
    every suite, ``missed on A, B`` if it fails on some, else ``open (not run on A, B)``.

    >>> c = {"s": {"r": {"meets": True}, "q": {"meets": False}}, "t": {"q": {"meets": True}}}
    >>> moonshot(c)
    {'r': 'open (not run on t)', 'q': 'missed on s'}
    """
    rules = list(dict.fromkeys(r for suite in cells.values() for r in suite))
    out = {}
    for rule in rules:
        missed = [s for s, c in cells.items() if rule in c and not c[rule]["meets"]]
        absent = [s for s, c in cells.items() if rule not in c]
        out[rule] = ("missed on " + ", ".join(missed) if missed
                     else "open (not run on " + ", ".join(absent) + ")" if absent else "met")
    return out


def _cell(c: dict | None) -> str:
    if c is None:
        return "not run"
    mark = "yes" if c["meets"] else "no"
    verdict = c["verdict"].split(" (")[0]  # "no task shown hurt (k of n ...)": k/n follows
    return f"{verdict} ({c['shown']}/{c['tasks']}), {c['gap']:+.3f}: {mark}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("suites", nargs="+", metavar="NAME=merged.json",
                   help="a suite's name and its merged verdicts")
    p.add_argument("--out", type=Path, help="write the cells and verdicts here (JSON)")
    args = p.parse_args(argv)
    cells: dict[str, dict[str, dict]] = {}
    loaded: dict[str, dict] = {}
    bests: dict[str, str] = {}
    gaps: dict[str, dict[str, agg.CI]] = {}
    for item in args.suites:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            sys.exit(f"error: {item!r} is not NAME=merged.json; e.g. swap=docs/.../merged.json")
        try:
            loaded[name] = json.loads(Path(path).read_text())
            cells[name] = suite_cells(loaded[name])
            bests[name], gaps[name] = suite_gaps(loaded[name])
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
            sys.exit(f"error: {path} is not the merged.json of merge_compare.py ({err}); "
                     "make it with `python scripts/merge_compare.py A/compare.json --out ...`")
    verdicts = moonshot(cells)
    suites = list(cells)
    worst = worst_gaps(gaps)
    print("Each cell: the protection verdict (tasks shown not hurt of all), mean AUC minus the "
          "best of none, the matched none-Mx and full, and whether the rule meets the moonshot "
          f"there (hurts no task, gap >= -{MARGIN}).\n")
    print("| rule | " + " | ".join(suites) + " | moonshot |\n|" + "---|" * (len(suites) + 2))
    for rule, verdict in verdicts.items():
        print(f"| {rule} | " + " | ".join(_cell(cells[s].get(rule)) for s in suites)
              + f" | {verdict} |")
    print("\nThe verdict across suites: per suite the rule's mean AUC minus the best arm's "
          "(in brackets after the suite's name; baselines included) [95% CI], and the worst "
          "such gap over the suites the rule ran on.\n")
    print("| rule | " + " | ".join(f"{s} ({bests[s]})" for s in suites)
          + " | worst gap |\n|" + "---|" * (len(suites) + 2))
    for rule, w in worst.items():
        row = [gaps[s][rule].format() if rule in gaps[s] else "not run" for s in suites]
        worst_text = f"{w['gap']['estimate']:+.3f} ({w['suite']})"
        if w["not_run"]:
            worst_text += ", not run on " + ", ".join(w["not_run"])
        print(f"| {rule} | " + " | ".join(row) + f" | {worst_text} |")
    if args.out:
        args.out.write_text(json.dumps({"suites": cells, "moonshot": verdicts,
                                        "best": bests, "worst_gap": worst,
                                        "to_best": {s: {r: g.__dict__ for r, g in by.items()}
                                                    for s, by in gaps.items()}},
                                       indent=1) + "\n")
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
