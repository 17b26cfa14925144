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

    python scripts/protection_summary.py families=F/merged.json swap=S/merged.json --out s.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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
    for item in args.suites:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            sys.exit(f"error: {item!r} is not NAME=merged.json; e.g. swap=docs/.../merged.json")
        try:
            cells[name] = suite_cells(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError, KeyError, ValueError) as err:
            sys.exit(f"error: {path} is not the merged.json of merge_compare.py ({err}); "
                     "make it with `python scripts/merge_compare.py A/compare.json --out ...`")
    verdicts = moonshot(cells)
    suites = list(cells)
    print("Each cell: the protection verdict (tasks shown not hurt of all), mean AUC minus the "
          "best of none, the matched none-Mx and full, and whether the rule meets the moonshot "
          f"there (hurts no task, gap >= -{MARGIN}).\n")
    print("| rule | " + " | ".join(suites) + " | moonshot |\n|" + "---|" * (len(suites) + 2))
    for rule, verdict in verdicts.items():
        print(f"| {rule} | " + " | ".join(_cell(cells[s].get(rule)) for s in suites)
              + f" | {verdict} |")
    if args.out:
        args.out.write_text(json.dumps({"suites": cells, "moonshot": verdicts}, indent=1) + "\n")
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
