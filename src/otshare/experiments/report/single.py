"""The report of one run directory: its learning curve per task and its last evaluation."""

from __future__ import annotations

from pathlib import Path

from otshare.experiments.report.common import FIG_DIR, Doc, Run, fmt, to_float


def single_run(doc: Doc, root: Path, run: Run) -> None:
    doc.add(f"## Run {run.name}", "", f"tasks: {', '.join(run.tasks)}; sharing "
            f"{run.config.get('sharing')}; seed {run.seed}; finished: {run.finished}", "")
    if not run.metrics:
        doc.add("no metrics yet", "")
        return
    from otshare.train.plots import plot_learning_curve

    path = plot_learning_curve(run.metrics, run.tasks, root / FIG_DIR / "learning_curve.png")
    doc.figure(path, root, "evaluation return per task")
    last = {r["task"]: r for r in run.metrics}
    doc.table(("task", "last step", "eval return", "success"),
              [(t, r["total_step"], fmt(to_float(r["eval_return"])),
                fmt(to_float(r["eval_success"])))
               for t, r in last.items()], "last evaluation")

