"""The beyond-the-thesis experiment: sharing across tasks that differ, with the field's baselines.

``otshare reproduce --only beyond`` runs one comparison (:mod:`otshare.experiments.comparison`) per
suite of :data:`PLAN`, each into ``OUT/beyond/<suite>/`` (its own ``compare.json``, runs and
``compare.md``), and the reproduction report judges the claims of
:mod:`otshare.experiments.report.beyond` on them. Suites, arms, seeds, budgets and the verdict
rules were fixed before any of these runs (docs/beyond.md):

=============  =====================================================  ===============  ======
suite          arms                                                   steps per task   seeds
=============  =====================================================  ===============  ======
``mt3``        none, full, ot, cds                                    40k              5
``families``   none, full, ot, cds, oracle                            15k              5
``conflict``   none, full, ot, cds, full+relabel, ot+relabel,         20k              5
               full+zero
=============  =====================================================  ===============  ======

``oracle`` runs only where groups are declared (on the other suites every task is its own group,
so it would be ``none``). ``--quick`` keeps the arms with 2 seeds and a tenth of the steps (MT3: a
tenth plus its 5000 random warm-up steps), labelled QUICK.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from otshare.experiments.comparison import (
    COMPARE_FILE,
    compare_specs,
    make_plan,
    parse_arms,
)
from otshare.experiments.sweep import rebase_outcomes, write_record

__all__ = ["EXPERIMENT", "PLAN", "BeyondSuite", "beyond_specs", "suite_config", "write_plans"]

EXPERIMENT = "beyond"


@dataclasses.dataclass(frozen=True)
class BeyondSuite:
    suite: str
    arms: str
    seeds: int = 5
    learner: str | None = None
    """The learner setting, where it is not the suite's own (None: the suite's)."""
    steps_per_task: int | None = None
    """The budget, where it is not the suite's own (None: the suite's)."""


PLAN: tuple[BeyondSuite, ...] = (
    # fixed before its runs (docs/beyond.md): MT3 at 40k with minigrid-nstep, the suite's then;
    # the suite has since moved to minigrid-dqn at 200k (docs/results/mt3-*)
    BeyondSuite("mt3", "none,full,ot,cds", learner="minigrid-nstep", steps_per_task=40_000),
    # families and conflict: with thesis, their learner when the plan was fixed; the suites have
    # since moved to sac-stable (docs/results/stability-2026-12-18)
    BeyondSuite("families", "none,full,ot,cds,oracle", learner="thesis"),
    BeyondSuite("conflict", "none,full,ot,cds,full+relabel,ot+relabel,full+zero",
                learner="thesis"),
)
QUICK_SEEDS = 2
EVAL_POINTS, QUICK_EVAL_POINTS = 20, 10
EVAL_EPISODES, QUICK_EVAL_EPISODES = 10, 5


def suite_config(name: str, quick: bool = False):
    """The base :class:`~otshare.config.TrainConfig` of a suite in this experiment: the suite's
    own defaults (:meth:`~otshare.experiments.suites.Suite.train_config`) with the plan's
    learner and budget where :data:`PLAN` fixes them."""
    from otshare.agents.settings import learner_setting
    from otshare.experiments.suites import get_suite

    entry = get_suite(name)
    plan = next((p for p in PLAN if p.suite == name), None)
    if plan is not None:
        entry = dataclasses.replace(
            entry, learner=plan.learner or entry.learner,
            steps_per_task=plan.steps_per_task or entry.steps_per_task)
    per_task = entry.steps_per_task
    if quick:
        warmup = learner_setting(entry.learner).hp.learning_starts
        per_task = per_task // 10 + (warmup if warmup > 1000 else 0)
    return entry.train_config(per_task, QUICK_EVAL_POINTS if quick else EVAL_POINTS,
                              QUICK_EVAL_EPISODES if quick else EVAL_EPISODES)


def beyond_specs(out: Path, quick: bool = False) -> list:
    """Every run of the experiment, suite after suite (:class:`~otshare.experiments.runner.RunSpec`)."""
    specs = []
    for entry in PLAN:
        seeds = range(QUICK_SEEDS if quick else entry.seeds)
        specs += compare_specs(suite_config(entry.suite, quick), parse_arms(entry.arms), seeds,
                               Path(out) / EXPERIMENT / entry.suite, "quick-" if quick else "")
    return specs


def write_plans(out: Path, quick: bool, outcomes: list[dict] | None = None,
                extra: dict | None = None) -> list[Path]:
    """Write each suite's ``compare.json`` (its plan; with the outcomes once run), so that each
    suite directory is a comparison ``otshare report`` can rebuild; return the suite dirs."""
    dirs = []
    for entry in PLAN:
        root = Path(out) / EXPERIMENT / entry.suite
        root.mkdir(parents=True, exist_ok=True)
        # outcomes of the sweep record: paths relative to ``out`` (or absolute, older records)
        mine = [o for o in rebase_outcomes(outcomes or [], root, out)
                if Path(o["run_dir"]).parent.parent == Path(".")]
        plan = {**make_plan(suite_config(entry.suite, quick), parse_arms(entry.arms),
                            range(QUICK_SEEDS if quick else entry.seeds), entry.suite, quick),
                **(extra or {}), "outcomes": mine}
        write_record(root / COMPARE_FILE, plan)
        dirs.append(root)
    return dirs
