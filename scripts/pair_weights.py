#!/usr/bin/env python3
"""The sharing weight of each pair of tasks in a comparison, ranked: which pairs a rule shares
most between.

Usage::

    .venv/bin/python scripts/pair_weights.py runs/mt5-al            # the ot arm
    .venv/bin/python scripts/pair_weights.py runs/mt5-al --rule cds

Reads ``compare.json`` (written by ``otshare compare`` or ``otshare report``): for the rule's arm,
the per-seed matrices of mean share weights (``[i][j]``: receiver ``i``, the other task ``j``).
A pair's weight is the mean of its two directions; the table gives it per pair as the mean over
seeds with the lowest and highest seed, both directions, and its rank (1 = shared most).
"""

from __future__ import annotations

import argparse
import json
import sys
from itertools import combinations
from pathlib import Path

import numpy as np


def pair_table(tasks: list[str], per_seed: list) -> list[dict]:
    """One row per unordered pair of tasks, highest mean weight first.

    ``per_seed`` is a list of (n, n) matrices with ``None`` (or NaN) where a pair was never drawn.
    A pair's weight in one seed is the mean of ``[i][j]`` and ``[j][i]`` (of the one that is
    drawn if only one is).

    >>> rows = pair_table(["a", "b", "c"], [[[None, 0.2, 0.6], [0.4, None, 0.1], [0.8, 0.3, None]],
    ...                                     [[None, 0.4, 0.4], [0.2, None, 0.1], [0.6, 0.1, None]]])
    >>> [(r["pair"], round(r["mean"], 3), r["rank"]) for r in rows]
    [('a + c', 0.6, 1), ('a + b', 0.3, 2), ('b + c', 0.15, 3)]
    >>> round(rows[0]["low"], 3), round(rows[0]["high"], 3), round(rows[0]["first_from_second"], 3)
    (0.5, 0.7, 0.5)
    """
    m = np.array([[[np.nan if v is None else float(v) for v in row] for row in seed]
                  for seed in per_seed], dtype=float)
    rows = []
    for i, j in combinations(range(len(tasks)), 2):
        with np.errstate(invalid="ignore"):
            per = np.nanmean(np.stack([m[:, i, j], m[:, j, i]]), axis=0)
        rows.append({"pair": f"{tasks[i]} + {tasks[j]}", "mean": float(np.nanmean(per)),
                     "low": float(np.nanmin(per)), "high": float(np.nanmax(per)),
                     "first_from_second": float(np.nanmean(m[:, i, j])),
                     "second_from_first": float(np.nanmean(m[:, j, i]))})
    rows.sort(key=lambda r: -r["mean"])
    for k, row in enumerate(rows, 1):
        row["rank"] = k
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a comparison folder (otshare compare --out)")
    parser.add_argument("--rule", default="ot", help="the arm whose weights to rank (default ot)")
    args = parser.parse_args(argv)
    path = args.folder / "compare.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        print(f"pair_weights: {path} cannot be read ({err}); give the --out folder of "
              "`otshare compare`, after its report is written", file=sys.stderr)
        return 2
    weights = (data.get("results") or {}).get("weights") or {}
    if args.rule not in weights:
        print(f"pair_weights: {path} has no weight matrix for {args.rule!r} (arms with one: "
              f"{', '.join(weights) or 'none'}); rules of constant weight have none",
              file=sys.stderr)
        return 2
    tasks = [t.removeprefix("MiniGrid-").removesuffix("-v0") for t in data.get("tasks", [])]
    per_seed = weights[args.rule]["per_seed"]
    print(f"{args.rule}: mean share weight per pair of tasks, {len(per_seed)} seeds "
          "(mean of the two directions; lowest and highest seed; each direction)")
    print("| rank | pair | weight | seeds' range | first from second | second from first |")
    print("|---|---|---|---|---|---|")
    for r in pair_table(tasks, per_seed):
        print(f"| {r['rank']} | {r['pair']} | {r['mean']:.3f} | {r['low']:.3f}-{r['high']:.3f} "
              f"| {r['first_from_second']:.3f} | {r['second_from_first']:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
