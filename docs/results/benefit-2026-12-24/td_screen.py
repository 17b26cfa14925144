"""A diagnostic chosen after the agree screen's results (not a rule's setting): at the end of
each run of a comparison of ``agree``, the share of the other tasks' buffered rows that agree's
test would let through, for several quantiles ``q``, by the row's kind (rewarded; ended
unrewarded; neither) and by whether the other task is of the receiver's declared group.

    .venv/bin/python docs/results/benefit-2026-12-24/td_screen.py runs/benefit-traps

Each receiver's threshold is the ``q``-quantile of its |TD errors| on all the rows of its own
buffer; its final learner judges all the rows of every other task's buffer (the run's reward
label is ``source``: the rows as stored). Prints the mean over runs and pairs as JSON.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from otshare.agents.registry import learner_of
from otshare.train import checkpoint
from otshare.train.buffer import Transitions
from otshare.train.policy import load_learner_state
from otshare.train.steps import to_batch

QUANTILES = (0.5, 0.75, 0.9)


def _rows(data: dict, size: int, task: int, learner, gamma):
    """The learner's batch of the first ``size`` rows of ``task``'s buffer."""
    fields = (None if data.get(f) is None else np.asarray(data[f])[task, :size]
              for f in Transitions._fields)
    return to_batch(learner, Transitions(*fields), gamma)


def run_shares(run: Path) -> dict:
    """``"q=..." -> kind -> share passed`` (and each kind's share of the rows) for one run."""
    saved = checkpoint.read_state(run / "checkpoint.msgpack", "")
    data = saved["buffers"]["data"]
    size = int(np.asarray(saved["buffers"]["size"]).ravel()[0])
    config, _ = load_learner_state(run, 0)
    learner = learner_of(config).load()
    gamma = config.sac.gamma if config.sac.n_step > 1 else None
    groups, n = config.group_ids, len(config.tasks)
    found: dict[str, dict[str, list]] = {f"q={q}": {} for q in QUANTILES}
    for i in range(n):
        _, state = load_learner_state(run, i)
        own = np.abs(np.asarray(learner.td_errors(state, _rows(data, size, i, learner, gamma))))
        for j in (j for j in range(n) if j != i):
            batch = _rows(data, size, j, learner, gamma)
            td = np.abs(np.asarray(learner.td_errors(state, batch)))
            rewarded, ended = np.asarray(batch.reward) > 0, np.asarray(batch.terminated) > 0
            family = "own family" if groups[i] == groups[j] else "other family"
            kinds = {"rewarded": rewarded, "ended unrewarded": ended & ~rewarded,
                     "neither": ~rewarded & ~ended}
            for q in QUANTILES:
                passed = td <= np.quantile(own, q)
                for kind, mask in kinds.items():
                    cell = found[f"q={q}"]
                    cell.setdefault(f"{family}, {kind}", []).append(
                        float(passed[mask].mean()) if mask.any() else float("nan"))
                    cell.setdefault(f"{family}, {kind} (share of rows)", []).append(
                        float(mask.mean()))
    return {q: {k: float(np.nanmean(v)) for k, v in d.items()} for q, d in found.items()}


def main(root: Path) -> dict:
    per_run = [run_shares(run) for run in sorted((root / "runs").iterdir())]
    return {q: {k: float(np.nanmean([r[q][k] for r in per_run])) for k in per_run[0][q]}
            for q in per_run[0]}


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1])), indent=1))
