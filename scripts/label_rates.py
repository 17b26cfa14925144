"""How often shared transitions are rewarded under each reward label, from a run's replay buffers.

Run from the repository root on the folder of a finished ``--share-reward relabel`` run::

    .venv/bin/python scripts/label_rates.py runs/conflict/runs/full+relabel-s0 [more run folders]

For every pair (other task j -> receiver i) it prints the fraction of j's stored transitions
that are rewarded as j's own environment gave them (``source``) and as receiver i's reward
function relabels them (``relabel``). A relabelled rate far above the source rate means the
receiver's reward function finds its goal in other tasks' data much more often than its own
task does; that is worth a look before reading a relabel result (docs/envs.md: reward functions).
Only runs with ``--share-reward relabel`` store the records relabelling reads.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def label_rates(run_dir: Path) -> np.ndarray:
    """(n, n, 2): ``[i, j]`` = (source, relabel) rewarded fraction of task j's buffer for receiver i."""
    from otshare.agents.registry import learner_of
    from otshare.config import load_config
    from otshare.sharing.labels import label_shared, relabel_spec
    from otshare.train.checkpoint import read_buffers
    from otshare.train.run_dir import RunPaths
    from otshare.train.tasks import make_task_env

    config = load_config(run_dir / "config.json")
    if config.share_reward != "relabel":
        raise ValueError(f"{run_dir} is a --share-reward {config.share_reward} run; its buffers "
                         "hold no relabel records (give a relabel run)")
    buffers = read_buffers(RunPaths(run_dir).checkpoint)
    envs = [make_task_env(s) for s in config.task_specs]
    relabel = relabel_spec(envs, list(config.tasks), [e.reset(seed=0)[1] for e in envs])
    n, size = len(envs), int(buffers.size)  # the tasks' buffers fill in step
    gamma = learner_of(config).hyper(config).gamma  # n-step rows are relabelled step by step
    out = np.zeros((n, n, 2))
    for j in range(n):
        reward, info = buffers.data.reward[j, :size], buffers.data.info[j, :size]
        terminated, steps = buffers.data.terminated[j, :size], buffers.data.steps[j, :size]
        for i in range(n):
            r, _ = label_shared("relabel", reward[None], terminated[None], info[None],
                                np.array([i]), relabel, steps[None], gamma)
            out[i, j] = (np.mean(reward > 0), np.mean(r[0] > 0))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders (with checkpoint.msgpack)")
    args = p.parse_args()
    for run in args.runs:
        try:
            rates = label_rates(run)
        except (OSError, ValueError) as err:
            sys.exit(f"label_rates: error: {err}")
        print(f"{run}: rewarded fraction of the other task's transitions, source / relabel")
        for i in range(rates.shape[0]):
            print("  " + "; ".join(f"{j}->{i}: {rates[i, j, 0]:.3f} / {rates[i, j, 1]:.3f}"
                                   for j in range(rates.shape[1])))


if __name__ == "__main__":
    main()
