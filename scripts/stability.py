#!/usr/bin/env python3
"""The stability of the runs of a comparison: for each run, the largest fall of a task's
evaluation return after it first reached a level (issue 17's target: no fall > 0.3 after 0.9).

Usage::

    .venv/bin/python scripts/stability.py runs/compare-rooms            # a compare folder
    .venv/bin/python scripts/stability.py runs/compare-rooms --level 0.9 --fall 0.3

For each run folder under ``DIR/runs`` (or ``DIR`` itself, if it is one run), each task: the first
evaluation at or above ``--level``, then the lowest evaluation after it; a run's fall is the
largest over its tasks (0 for a task that never reached the level). Prints one line per run and
the count of runs whose fall exceeds ``--fall``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "src"))

from otshare.train.run_dir import RunPaths, read_rows  # noqa: E402


def largest_fall(rows: list[dict], level: float) -> float:
    """The largest fall of a task's ``eval_return`` after its first evaluation at ``level``.

    >>> rows = [{"task_index": "0", "eval_return": v} for v in ("0.2", "0.95", "0.4", "0.97")]
    >>> round(largest_fall(rows, 0.9), 3)
    0.55
    """
    worst = 0.0
    for task in sorted({r["task_index"] for r in rows}):
        ys = [float(r["eval_return"]) for r in rows if r["task_index"] == task]
        hit = next((k for k, y in enumerate(ys) if y >= level), None)
        if hit is not None:
            worst = max(worst, ys[hit] - min(ys[hit:]))
    return worst


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--level", type=float, default=0.9)
    parser.add_argument("--fall", type=float, default=0.3)
    args = parser.parse_args()
    root = args.folder
    runs = [root] if RunPaths(root).metrics.is_file() else sorted(
        p for p in (root / "runs").glob("*") if RunPaths(p).metrics.is_file())
    if not runs:
        print(f"stability: no run folder in {root}", file=sys.stderr)
        return 2
    falls = 0
    for run in runs:
        fall = largest_fall(read_rows(RunPaths(run).metrics), args.level)
        falls += fall > args.fall
        print(f"{run.name:24s} largest fall after first reaching {args.level}: {fall:.3f}"
              + ("  FALLS" if fall > args.fall else ""))
    print(f"{falls} of {len(runs)} runs fall by more than {args.fall}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
