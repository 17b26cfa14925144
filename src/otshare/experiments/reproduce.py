"""The thesis's experiments as named groups of runs, and ``reproduce``: run them, then report.

=============  =======================================================================  ==========
name           what                                                                      thesis
=============  =======================================================================  ==========
``toy``        OT distances of the three toy agents (computed, no training)              Table 4.1
``ppo-corner`` PPO alone on the TopLeft, TopRight, BottomRight rooms, one run per        Tables 4.3,
               (room, seed); 100 evaluation episodes; state-visitation rollouts          4.4, Fig 4.4
``left-right`` SAC on the left and right rooms, sharing none / full / ot                  Fig. 4.6
``multicolor`` SAC on the multi-colour room with 2, 4, 6 agents x none / full / ot        Figs. 4.8, 4.9
``beyond``     beyond the thesis: the MT3, families and conflict suites x none, full,      (new)
               ot, cds, oracle and reward labels (:mod:`otshare.experiments.beyond`)
=============  =======================================================================  ==========

The thesis experiments' tasks, seeds, rules and sizes are
:mod:`otshare.experiments.thesis_setup`'s. ``quick=True`` gives a reduced version of every
experiment (fewer seeds and steps, see :data:`~otshare.experiments.thesis_setup.QUICK` and
``docs/reproduce.md``) sized to finish within 15 minutes on a 2-core machine;
its run names start with ``quick-`` and the report says QUICK in its title and every caption.

Layout of a sweep directory::

    OUT/sweep.json                       what was run, when, where, how long, the outcomes
                                         (written by :mod:`otshare.experiments.sweep`)
    OUT/toy/table.json                   Table 4.1
    OUT/<experiment>/<run name>/         one run directory per run (see docs/train.md),
                                         plus done.json, log.txt (and visitation_task0.npz)
    OUT/report.md, OUT/figures/*.png     the report (otshare.experiments.report)
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Sequence
from pathlib import Path

from otshare.errors import UserError
from otshare.experiments.beyond import EXPERIMENT as BEYOND
from otshare.experiments.named import unknown
from otshare.experiments.runner import RunSpec
from otshare.experiments.sweep import (
    SWEEP_FILE,
    RunOptions,
    first_started,
    interrupted_invocations,
    now,
    read_record,
    run_recorded,
)
from otshare.experiments.thesis_setup import (
    AGENT_COUNTS,
    CORNER_TASKS,
    SIZES,
    THESIS_EXPERIMENTS,
    THESIS_RULES,
)
from otshare.provenance import command_line, machine_info

__all__ = [
    "EXPERIMENTS",
    "VISITATION_EPISODES",
    "experiment_specs",
    "reproduce",
    "visitation_post",
]

EXPERIMENTS: tuple[str, ...] = (*THESIS_EXPERIMENTS, BEYOND)
"""Experiment names, in the order they run (and appear in the report)."""

VISITATION_EPISODES = 100
"""Episodes of each trained PPO policy rolled out for its heatmap (thesis Fig. 4.4: 100)."""


def _eval_every(total_steps: int, n_tasks: int, points: int) -> int:
    return max(1, (total_steps // n_tasks) // points)


def experiment_specs(name: str, out: Path, quick: bool = False) -> list[RunSpec]:
    """The runs of experiment ``name`` (one of :data:`EXPERIMENTS`) under the sweep dir ``out``.

    ``toy`` has no runs (it is computed directly) and returns ``[]``.
    """
    from otshare.config import TrainConfig
    from otshare.experiments.presets import get_preset

    if name not in EXPERIMENTS:
        raise unknown("experiment", name, EXPERIMENTS)
    if name == BEYOND:
        from otshare.experiments.beyond import beyond_specs

        return beyond_specs(out, quick)
    sizes = SIZES["quick" if quick else "full"]
    prefix = "quick-" if quick else ""
    root = Path(out) / name
    specs: list[RunSpec] = []
    if name == "ppo-corner":
        for setting, task in CORNER_TASKS.items():
            for seed in sizes.ppo_seeds:
                cfg = TrainConfig(tasks=(task,), algo="ppo", sharing="none", seed=seed,
                                  total_steps=sizes.ppo_steps,
                                  eval_episodes=sizes.ppo_eval_episodes)
                run = f"{prefix}ppo-{setting}-s{seed}"
                specs.append(RunSpec(run, cfg, root / run,
                                     ("otshare.experiments.reproduce:visitation_post",)))
    elif name == "left-right":
        base = get_preset("left-right")
        for sharing in THESIS_RULES:
            for seed in sizes.left_right_seeds:
                cfg = dataclasses.replace(
                    base, sharing=sharing, seed=seed, total_steps=sizes.left_right_steps,
                    eval_every=_eval_every(sizes.left_right_steps, 2, sizes.eval_points),
                    eval_episodes=sizes.eval_episodes)
                run = f"{prefix}left-right-{sharing}-s{seed}"
                specs.append(RunSpec(run, cfg, root / run))
    elif name == "multicolor":
        for k in AGENT_COUNTS:
            base = get_preset(f"multicolor-{k}")
            for sharing in THESIS_RULES:
                for seed in sizes.multicolor_seeds:
                    cfg = dataclasses.replace(
                        base, sharing=sharing, seed=seed, total_steps=sizes.multicolor_steps,
                        eval_every=_eval_every(sizes.multicolor_steps, k, sizes.eval_points),
                        eval_episodes=sizes.eval_episodes)
                    run = f"{prefix}multicolor-{k}agents-{sharing}-s{seed}"
                    specs.append(RunSpec(run, cfg, root / run))
    return specs


def visitation_post(run_dir: Path) -> None:
    """Roll out each trained policy of a run for its state-visitation heatmap (thesis Fig. 4.4).

    Writes ``visitation_task<i>.npz`` (``probs``, ``counts``, ``walls``, ``goals``, returns and
    lengths) with :data:`VISITATION_EPISODES` episodes of the *sampled* policy (as the evaluation
    of Table 4.3), first reset seeded with the run seed.
    """
    import numpy as np

    from otshare.config import load_config
    from otshare.envs.visitation import state_visitation
    from otshare.train.policy import load_policy
    from otshare.train.tasks import make_task_env

    run_dir = Path(run_dir)
    config = load_config(run_dir / "config.json")
    for i, spec in enumerate(config.task_specs):
        policy = load_policy(run_dir, i, greedy=False, seed=config.seed)
        env = make_task_env(spec)
        vis = state_visitation(env, policy, VISITATION_EPISODES, seed=config.seed)
        env.close()
        np.savez(
            run_dir / f"visitation_task{i}.npz", probs=vis.probs, counts=vis.counts,
            walls=vis.walls, goals=np.array([(x, y) for x, y, _ in vis.goals], dtype=np.int64),
            goal_colors=np.array([c for _, _, c in vis.goals]),
            episode_returns=vis.episode_returns, episode_lengths=vis.episode_lengths,
            include_start=vis.include_start,
        )


def _toy(out: Path) -> None:
    from otshare.ot.toy import toy_table

    path = out / "toy" / "table.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([r.as_dict() for r in toy_table()], indent=2) + "\n")


def _check_only(only: str | Sequence[str] | None) -> list[str]:
    if only is None:
        return list(EXPERIMENTS)
    names = [only] if isinstance(only, str) else list(only)
    names = [n for part in names for n in part.split(",") if n]
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown or not names:
        raise UserError(
            f"unknown experiment {', '.join(map(repr, unknown)) or '(none given)'}; "
            f"choose from {', '.join(EXPERIMENTS)}"
        )
    return [n for n in EXPERIMENTS if n in names]


def reproduce(
    out: Path,
    quick: bool = False,
    only: str | Sequence[str] | None = None,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> Path:
    """Run the experiments (all, or ``only`` these names) into ``out`` and build the report.

    Finished runs in ``out`` are skipped and interrupted ones continued, so calling it again after
    an interruption picks up where it stopped. A full and a quick sweep cannot share ``out``.

    Returns the path of ``report.md``. Failed runs do not stop the sweep; they are listed in
    ``sweep.json`` and in the report (with their logs).
    """
    from otshare.experiments.report import build_report

    names = _check_only(only)
    out = Path(out)

    def conflict(previous: dict) -> str | None:
        if bool(previous.get("quick")) == bool(quick):
            return None
        kind = "quick" if previous.get("quick") else "full"
        return (f"{out} holds a {kind} reproduction; use another --out for a "
                f"{'quick' if quick else 'full'} one")

    sweep_path = out / SWEEP_FILE
    previous = read_record(sweep_path, conflict)
    started = now()
    record = {
        "quick": bool(quick),
        "experiments": sorted(set(previous.get("experiments", [])) | set(names),
                              key=EXPERIMENTS.index),
        "started": started,
        "backend": backend,
        "address": address,
        "workers": workers or os.cpu_count(),
        "machine": machine_info(),
        "command": command_line(),
        "first_started": first_started(previous, started),
        "interrupted_invocations": interrupted_invocations(previous),
    }
    specs = [s for n in names for s in experiment_specs(n, out, quick)]

    def before_runs() -> None:
        if "toy" in names:
            _toy(out)
        if BEYOND in names:
            from otshare.experiments.beyond import write_plans

            write_plans(out, quick, extra=_suite_record(record))

    written = run_recorded(sweep_path, previous, record, specs,
                           RunOptions(backend, workers, address, progress),
                           before_runs=before_runs, count_invocations=True)
    if BEYOND in names:
        from otshare.experiments.beyond import write_plans

        write_plans(out, quick, written["outcomes"], _suite_record(written))
    return build_report(out)


def _suite_record(record: dict) -> dict:
    """What each beyond suite's ``compare.json`` says of the invocation that ran it."""
    keys = ("started", "first_started", "finished", "wall_time_s", "backend", "workers",
            "machine", "command")
    return {k: record.get(k) for k in keys}
