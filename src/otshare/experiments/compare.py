"""``otshare compare``: every arm x seed on one task set, then a report of the arms.

A comparison is an experiment like the thesis's: its runs go through the same runner
(:func:`otshare.experiments.runner.run_all`: finished runs skipped, killed runs resumed, a failed
run isolated) under the same record (:mod:`otshare.experiments.sweep`), and its report
(:mod:`otshare.experiments.report.compare`) uses the same statistics and verdict rules as the
reproduction's. What a comparison is (its arms, directory layout, runs and plan) is defined in
:mod:`otshare.experiments.comparison`, below the report, which reads it; this module runs a
comparison and then writes its report, so it sits above both.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from otshare.config import config_json
from otshare.errors import UserError
from otshare.experiments.comparison import (
    COMPARE_FILE,
    MIN_TASKS,
    Arm,
    compare_specs,
    flag_for,
    folder_lock,
    learner_that_continues,
    make_plan,
    setting_differences,
    shared_settings,
    with_matched,
)
from otshare.experiments.sweep import (
    RunOptions,
    first_started,
    now,
    read_record,
    run_recorded,
)
from otshare.provenance import command_line, machine_info

__all__ = ["RunsFailed", "check_inputs", "check_runnable", "command_history", "compare"]


class RunsFailed(RuntimeError):
    """Some runs of a comparison failed; the others finished and the report was written.

    Attributes
    ----------
    report : Path
        ``compare.md`` (its statistics leave the failed runs out).
    failed : list of dict
        The failed runs' outcomes (``name``, ``error``, ``log`` relative to the folder).
    """

    def __init__(self, report: Path, failed: list[dict]):
        self.report, self.failed = Path(report), failed
        names = "; ".join(f"{o['name']} ({o.get('error')}; log: "
                          f"{Path(report).parent / o['log']})" for o in failed)
        super().__init__(f"{len(failed)} run(s) failed and are not in the report: {names}")


def check_inputs(base, seeds: Sequence[int], out: Path, backend: str = "local",
                 workers: int | None = None) -> None:
    """Raise ``ValueError`` (one line) if the comparison cannot run, before anything is written:
    fewer than :data:`MIN_TASKS` tasks, no seeds, a bad ``--workers`` or ``--backend``, or an
    ``out`` that is a file or holds an ``otshare train`` run."""
    from otshare.train.run_dir import RunPaths

    if len(base.tasks) < MIN_TASKS:
        raise UserError(f"compare needs at least {MIN_TASKS} tasks (it compares how tasks "
                         f"share experience), got {len(base.tasks)}: give two or more with "
                         "--tasks, or a --suite; to train one task use otshare train")
    if not seeds:
        raise UserError("--seeds must be at least 1")
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")
    if backend not in ("local", "ray"):
        raise UserError(f"--backend must be local or ray, got {backend!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; give a directory")
    run = RunPaths(out)
    if run.config.exists() or run.metrics.exists():
        raise UserError(f"--out {out} holds an otshare train run (its {run.config.name} or "
                         f"{run.metrics.name}); choose another --out for the comparison")


def check_runnable(base, arms: Sequence[Arm]) -> None:
    """Raise ``ValueError`` before anything is written if some arm cannot run: JAX can start
    its platform, every arm's config is valid, the tasks exist with equal spaces, and
    relabelling tasks can relabel."""
    from otshare.experiments.runner import environment
    from otshare.train.tasks import check_run
    from otshare.train.platform import check_platform

    # this process only checks and records: JAX must not take a GPU's memory for it that the
    # runs' worker processes will want (the variable is set for the check alone)
    with environment({"XLA_PYTHON_CLIENT_PREALLOCATE": "false"}):
        check_platform()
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
    matched: bool = True,
    notes: Sequence[str] = (),
) -> Path:
    """Run every arm x seed of ``base`` (a :class:`~otshare.config.TrainConfig`) into ``out`` and
    write the report; return the path of ``compare.md``.

    With ``matched`` (the default), a comparison of ``none`` with a sharing rule also runs the
    matched baseline ``none-Mx`` (:func:`~otshare.experiments.comparison.with_matched`): ``none``
    with as many own-data updates per round as the sharing rules make updates, against which the
    report judges every "sharing helps".

    Calling it again with the same tasks continues: finished runs are skipped, interrupted ones
    resumed, and new arms or seeds are added to the comparison. The folder is locked while this
    call trains into it (:func:`folder_lock`). ``notes`` go to stderr once every check has
    passed, before the first run starts.

    Raises
    ------
    RunsFailed
        After the report is written, when some run of this call failed.
    """
    from otshare.experiments.report.compare import build_compare_report

    arms, seeds = tuple(arms), tuple(seeds)
    if matched:
        arms = with_matched(arms, base)
    out = Path(out)
    check_inputs(base, seeds, out, backend, workers)  # everything is checked before any write

    def conflict(previous: dict) -> str | None:
        if (shared_settings(previous.get("base", {})) != shared_settings(config_json(base))
                or bool(previous.get("quick")) != bool(quick)):
            learner = learner_that_continues(previous.get("base", {}), base)
            if learner is not None and bool(previous.get("quick")) == bool(quick):
                return (f"{out} holds a comparison made with the learner setting {learner!r}; "
                        f"add --learner {learner} to continue it, or choose another --out")
            stored = shared_settings(previous.get("base", {}))
            diffs = setting_differences(stored, shared_settings(config_json(base)))
            if bool(previous.get("quick")) != bool(quick):
                diffs.append("quick")
            flags = [flag_for(stored, d) for d in diffs if d not in ("tasks", "groups", "quick")]
            hint = f"; to continue it, add {' '.join(flags)}" if flags and len(flags) == len(
                diffs) else ""
            return (f"{out} holds a comparison with other settings ({', '.join(diffs)}); "
                    f"choose another --out, or the same flags to continue it{hint}")
        return None

    check_runnable(base, arms)
    prefix = "quick-" if quick else ""
    specs = compare_specs(base, arms, seeds, out, prefix)
    read_record(out / COMPARE_FILE, conflict)  # a folder this cannot continue: refused as it is
    with folder_lock(out):  # from here on, this command alone writes into out
        for note in notes:
            print(note, file=sys.stderr, flush=True)
        previous = read_record(out / COMPARE_FILE, conflict)
        plan = make_plan(base, arms, set(previous.get("seeds", [])) | set(seeds), suite, quick)
        plan["arms"] = list(previous.get("arms", []))
        plan["arms"] += [a.name for a in arms if a.name not in plan["arms"]]
        started = now()
        command = command_line()
        plan.update({
            "started": started,
            "first_started": first_started(previous, started),
            "backend": backend,
            "workers": workers or os.cpu_count(),
            "machine": machine_info(),
            "command": command,
            "command_history": command_history(previous, command, started, arms, seeds),
        })
        record = run_recorded(out / COMPARE_FILE, previous, plan, specs,
                              RunOptions(backend, workers, address, progress))
        report = build_compare_report(out)
    mine = {s.name for s in specs}
    failed = [o for o in record["outcomes"] if o["name"] in mine and o["status"] == "failed"]
    if failed:
        raise RunsFailed(report, failed)
    return report


def command_history(previous: dict, command: list[str], started: str,
                    arms: Sequence[Arm], seeds: Sequence[int]) -> list[dict]:
    """The record's ``command_history``: every command that trained into the folder, in order, with
    the arms and seeds it asked for (so a report names the commands its runs came from, not
    only the last one). A record written before this list existed starts it with its last
    ``command``, whose arms and seeds are not known."""
    history = list(previous.get("command_history", []))
    if not history and previous.get("command"):
        history.append({"command": previous["command"], "started": previous.get("started"),
                        "arms": None, "seeds": None})
    history.append({"command": list(command), "started": started,
                    "arms": [a.name for a in arms], "seeds": sorted(seeds)})
    return history
