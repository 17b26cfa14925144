"""``otshare compare``: every arm x seed on one task set, then a report of the arms.

A comparison is an experiment like the thesis's: its runs go through the same runner
(:func:`otshare.experiments.runner.run_all`: finished runs skipped, killed runs resumed, a failed
run isolated) under the same record (:mod:`otshare.experiments.sweep`), and its report
(:mod:`otshare.experiments.report.compare`) uses the same statistics and verdict rules as the
reproduction's. What a comparison is (its arms, directory layout, runs and plan) is defined in
:mod:`otshare.experiments.comparison`; the names below are re-exported from there.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

from otshare.experiments.comparison import (
    COMPARE_FILE,
    MIN_TASKS,
    RUNS_DIR,
    Arm,
    arm_of,
    compare_specs,
    config_json,
    learner_that_continues,
    make_plan,
    parse_arms,
    quick_sizes,
    shared_settings,
)
from otshare.experiments.sweep import (
    RunOptions,
    first_started,
    now,
    read_record,
    run_recorded,
)
from otshare.provenance import command_line, machine_info

__all__ = ["COMPARE_FILE", "MIN_TASKS", "RUNS_DIR", "Arm", "arm_of", "check_inputs",
           "check_runnable", "compare", "compare_specs", "make_plan", "parse_arms", "quick_sizes"]

"""A comparison compares how tasks share experience: with one task there is nothing to share."""


def check_inputs(base, seeds: Sequence[int], out: Path, backend: str = "local",
                 workers: int | None = None) -> None:
    """Raise ``ValueError`` (one line) if the comparison cannot run, before anything is written:
    fewer than :data:`MIN_TASKS` tasks, no seeds, a bad ``--workers`` or ``--backend``, or an
    ``out`` that is a file or holds an ``otshare train`` run."""
    from otshare.train.run_dir import RunPaths

    if len(base.tasks) < MIN_TASKS:
        raise ValueError(f"compare needs at least {MIN_TASKS} tasks (it compares how tasks "
                         f"share experience), got {len(base.tasks)}: give two or more with "
                         "--tasks, or a --suite; to train one task use otshare train")
    if not seeds:
        raise ValueError("--seeds must be at least 1")
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    if backend not in ("local", "ray"):
        raise ValueError(f"--backend must be local or ray, got {backend!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a directory")
    run = RunPaths(out)
    if run.config.exists() or run.metrics.exists():
        raise ValueError(f"--out {out} holds an otshare train run (its {run.config.name} or "
                         f"{run.metrics.name}); choose another --out for the comparison")


def check_runnable(base, arms: Sequence[Arm]) -> None:
    """Raise ``ValueError`` before anything is written if some arm cannot run: every arm's
    config is valid, the tasks exist with equal spaces, and relabelling tasks can relabel."""
    from otshare.train.loop import check_run

    configs = [dataclasses.replace(base, sharing=a.rule, share_reward=a.label) for a in arms]
    check_run(configs[0])
    for cfg in configs[1:]:
        if cfg.share_reward == "relabel":
            check_run(cfg)


def compare(
    base,
    arms: Sequence[Arm],
    seeds: Sequence[int],
    out: Path,
    suite: str | None = None,
    quick: bool = False,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
) -> Path:
    """Run every arm x seed of ``base`` (a :class:`~otshare.config.TrainConfig`) into ``out`` and
    write the report; return the path of ``compare.md``.

    Calling it again with the same tasks continues: finished runs are skipped, interrupted ones
    resumed, and new arms or seeds are added to the comparison.
    """
    from otshare.experiments.report.compare import build_compare_report

    arms, seeds = tuple(arms), tuple(seeds)
    out = Path(out)
    check_inputs(base, seeds, out, backend, workers)  # everything is checked before any write

    def conflict(previous: dict) -> str | None:
        if (shared_settings(previous.get("base", {})) != shared_settings(config_json(base))
                or bool(previous.get("quick")) != bool(quick)):
            learner = learner_that_continues(previous.get("base", {}), base)
            if learner is not None and bool(previous.get("quick")) == bool(quick):
                return (f"{out} holds a comparison made with the learner setting {learner!r}; "
                        f"add --learner {learner} to continue it, or choose another --out")
            return (f"{out} holds a comparison with other tasks or settings; choose another "
                    "--out (or the same flags to continue it)")
        return None

    previous = read_record(out / COMPARE_FILE, conflict)
    check_runnable(base, arms)
    prefix = "quick-" if quick else ""
    specs = compare_specs(base, arms, seeds, out, prefix)
    plan = make_plan(base, arms, set(previous.get("seeds", [])) | set(seeds), suite, quick)
    plan["arms"] = list(previous.get("arms", []))
    plan["arms"] += [a.name for a in arms if a.name not in plan["arms"]]
    started = now()
    plan.update({
        "started": started,
        "first_started": first_started(previous, started),
        "backend": backend,
        "workers": workers or os.cpu_count(),
        "machine": machine_info(),
        "command": command_line(),
    })
    run_recorded(out / COMPARE_FILE, previous, plan, specs,
                 RunOptions(backend, workers, address, progress))
    return build_compare_report(out)
