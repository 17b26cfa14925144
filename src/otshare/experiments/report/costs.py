"""What a comparison's runs cost: agent-updates per second that measure the rule (compilation
and start-up apart), from the record files of each run."""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

from otshare.agents.config import updates_due
from otshare.experiments.report.common import Run, to_float
from otshare.train.run_dir import read_done

__all__ = ["RunCost", "run_cost"]


@dataclass(frozen=True)
class RunCost:
    """What a run cost (seconds of its process; NaN where it was not measured).

    Attributes
    ----------
    updates_per_s : float
        Agent-updates (self updates plus share updates) per second of training time, over the
        evaluation windows *after* the first window that holds updates: the first update of a
        process compiles the jitted steps, and a worker that ran an equal run before does not
        compile again, so only the later windows measure the rule. NaN with fewer than two
        windows holding updates.
    warmup_s : float
        Training time up to the end of the first window with updates (the random-action steps
        before learning starts and the compilation): depends on the runs the worker ran before.
    run_s : float
        The whole run as ``done.json`` has it: the process's start-up (imports, JAX), training,
        evaluations and the figure; also depends on what the worker ran before.
    """

    updates_per_s: float
    warmup_s: float
    run_s: float


def run_cost(run: Run) -> RunCost:
    """The cost of ``run`` (:class:`RunCost`) from its ``metrics.csv`` (each window's end
    ``agent_step`` and cumulative training ``wall_time_s``), ``sharing.csv`` (each window's share
    ``updates`` per pair), its config (the replay settings of the learner's hyper-parameters,
    ``config[config["algo"]]``, counted by :func:`otshare.agents.config.updates_due`) and
    ``done.json``."""
    cfg = run.config
    n = max(len(run.tasks), 1)
    hp = cfg.get(cfg.get("algo", "sac"), {}) or {}
    replay = SimpleNamespace(learning_starts=int(hp.get("learning_starts", 0)),
                             update_frequency=max(int(hp.get("update_frequency", 1)), 1),
                             gradient_steps=int(hp.get("gradient_steps", 1)))
    wall: dict[int, float] = {}
    for row in run.metrics:
        step, t = to_float(row.get("agent_step")), to_float(row.get("wall_time_s"))
        if not (math.isnan(step) or math.isnan(t)):
            wall[int(step)] = t
    share: dict[int, float] = {}
    # with share_update "mixed" the shared rows are in the receiver's one update: none extra
    if cfg.get("sharing", "none") != "none" and cfg.get("share_update") != "mixed":
        for row in run.sharing:
            step, k = to_float(row.get("agent_step")), to_float(row.get("updates"))
            if not (math.isnan(step) or math.isnan(k)):
                share[int(step)] = share.get(int(step), 0.0) + k
    steps = sorted(wall)
    updates = [n * updates_due(replay, lo, hi) + share.get(hi, 0.0)
               for lo, hi in zip([0] + steps[:-1], steps)]
    first = next((k for k, u in enumerate(updates) if u > 0), None)
    rate = warmup = math.nan
    if first is not None:
        warmup = wall[steps[first]]
        time_after = wall[steps[-1]] - warmup
        if first < len(steps) - 1 and time_after > 0:
            rate = sum(updates[first + 1:]) / time_after
    return RunCost(rate, warmup, _wall(run))


def _wall(run: Run) -> float:
    """The run's whole time as ``done.json`` records it (NaN if it does not)."""
    try:
        return float(read_done(run.path).get("wall_time_s", math.nan))
    except (TypeError, ValueError):
        return math.nan
