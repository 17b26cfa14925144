"""The numbers of a comparison's report, on hand-made runs (no training): the final window, the
whole-run AUC and the per-task intervals over seeds."""

import json
import re

import numpy as np
import pytest

from otshare import checks
from otshare.config import TrainConfig
from otshare.experiments import aggregate as agg
from otshare.experiments.report.common import N_BOOT
from otshare.experiments.report.compare import build_compare_report, load_arms

TASKS = ("A-v0", "B-v0")
SEEDS = (0, 1, 2)
STEPS = np.arange(1, 11) * 10  # 10 evaluations per task


def _value(seed, task, k):
    """The evaluation return of a run at its k-th evaluation: linear in k, so its AUC is the mean
    of the first and last values, and every seed and task at its own level."""
    return seed + 10 * task + k / 10


def _write(write_run, root):
    for seed in SEEDS:
        cfg = checks.unchecked(TrainConfig, tasks=TASKS, sharing="none", seed=seed, total_steps=100 * len(TASKS))
        metrics = [{"task": t, "task_index": i, "agent_step": s, "total_step": s * len(TASKS),
                    "eval_return": _value(seed, i, k), "wall_time_s": 1.0}
                   for k, s in enumerate(STEPS) for i, t in enumerate(TASKS)]
        write_run(root / "runs" / f"none-s{seed}", cfg, metrics, sharing=[])


def test_final_is_the_mean_of_the_last_20_percent_of_evaluations(tmp_path, write_run):
    _write(write_run, tmp_path)
    arms, unfinished = load_arms(tmp_path)
    assert not unfinished and list(arms) == ["none"]
    a = arms["none"]
    want_final = [[(_value(s, t, 8) + _value(s, t, 9)) / 2 for t in range(2)] for s in SEEDS]
    want_auc = [[(_value(s, t, 0) + _value(s, t, 9)) / 2 for t in range(2)] for s in SEEDS]
    np.testing.assert_allclose(a.final, want_final)  # the last 2 of 10 evaluations
    np.testing.assert_allclose(a.auc, want_auc)


def _cells(text, rule, caption):
    """The cells of ``rule``'s row in the table under ``caption``, as (estimate, low, high)."""
    after = text.split(caption, 1)[1].split("\n\n", 2)[1]  # the table after the caption
    (line,) = [x for x in after.splitlines() if x.startswith(f"| {rule} |")]
    return [tuple(map(float, re.match(r"\s*(\S+) \[(\S+), (\S+)\]", c).groups()))
            for c in line.strip("|").split("|")[1:]]


def test_per_task_auc_interval_is_over_the_seeds_of_that_task(tmp_path, write_run):
    (tmp_path / "compare.json").write_text(json.dumps(
        {"kind": "compare", "suite": None, "quick": False, "tasks": list(TASKS), "groups": [],
         "arms": ["none"], "seeds": list(SEEDS), "base": {}}))
    _write(write_run, tmp_path)
    text = build_compare_report(tmp_path).read_text()
    cells = _cells(text, "none", "AUC per task [95% CI over seeds]*")
    assert len(cells) == len(TASKS)
    for t, (est, low, high) in enumerate(cells):
        column = np.array([(_value(s, t, 0) + _value(s, t, 9)) / 2 for s in SEEDS])
        ci = agg.bootstrap_ci(column, agg.mean, N_BOOT)
        assert est == pytest.approx(column.mean(), abs=1e-3)  # 1.45 and 11.45
        assert (low, high) == pytest.approx((ci.low, ci.high), abs=1.5e-3)
        assert column.min() <= low < est < high <= column.max()
    res = json.loads((tmp_path / "compare.json").read_text())["results"]["arms"]["none"]
    assert res["final"]["estimate"] == pytest.approx(np.mean(
        [(_value(s, t, 8) + _value(s, t, 9)) / 2 for s in SEEDS for t in range(2)]))
