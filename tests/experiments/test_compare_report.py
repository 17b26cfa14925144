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


LEVELS = {"none": (0.5, 0.5), "full": (0.6, 0.3), "ot": (0.55, 0.5), "cds": (0.5, 0.45)}
"""Each arm's evaluation return per task (every evaluation; seed s adds NOISE[arm] * s): full
gains on task 0 and hurts task 1; ot gains on task 0 less and leaves task 1 as none has it; cds
is so noisy that its task-1 interval straddles -0.02: neither shown hurt nor shown not hurt, so
the verdict says that no task is shown hurt, and not that it protects."""
NOISE = {"none": 0.005, "full": 0.005, "ot": 0.005, "cds": 0.1}


def test_protection_table_names_the_hurt_task_and_the_gain_over_full(tmp_path, write_run):
    from otshare.train.progress import short_task

    (tmp_path / "compare.json").write_text(json.dumps(
        {"kind": "compare", "suite": None, "quick": False, "tasks": list(TASKS), "groups": [],
         "arms": list(LEVELS), "seeds": list(SEEDS), "base": {}}))
    for rule, levels in LEVELS.items():
        for seed in SEEDS:
            cfg = checks.unchecked(TrainConfig, tasks=TASKS, sharing=rule, seed=seed,
                                   total_steps=100 * len(TASKS))
            metrics = [{"task": t, "task_index": i, "agent_step": s, "total_step": s * 2,
                        "eval_return": levels[i] + NOISE[rule] * seed, "wall_time_s": 1.0}
                       for s in STEPS for i, t in enumerate(TASKS)]
            write_run(tmp_path / "runs" / f"{rule}-s{seed}", cfg, metrics, sharing=[])
    text = build_compare_report(tmp_path).read_text()
    res = json.loads((tmp_path / "compare.json").read_text())["results"]["protection"]
    assert set(res) == {"full", "ot", "cds"}  # none is the baseline, not a row
    assert res["full"]["verdict"] == f"hurts {short_task(TASKS[1], True)}"
    assert res["ot"]["verdict"] == "protects"
    assert res["cds"]["verdict"] == "no task shown hurt (1 of 2 shown not hurt)"
    low, high = res["cds"]["per_task"][1]["low"], res["cds"]["per_task"][1]["high"]
    assert low < -0.02 < high  # straddles: not wholly below, not shown above
    assert res["ot"]["tasks_shown_not_hurt"] == 2 and res["full"]["tasks_shown_not_hurt"] == 1
    for rule in ("full", "ot", "cds"):
        for t, d in enumerate(res[rule]["per_task"]):
            want = LEVELS[rule][t] - LEVELS["none"][t] + (NOISE[rule] - NOISE["none"])
            assert d["estimate"] == pytest.approx(want, abs=1e-9)
            assert d["low"] <= want + 1e-9 and d["high"] >= want - 1e-9
    gain = res["ot"]["gain_over_full"]
    assert gain["estimate"] == pytest.approx((0.55 + 0.5 - 0.6 - 0.3) / 2)
    assert gain["low"] > 0 and res["full"]["gain_over_full"] is None
    line = [x for x in text.splitlines() if x.startswith("| ot |") and "protects" in x]
    assert line and "ot > full" in line[0]


def test_a_protection_verdict_needs_enough_seeds_of_both_arms():
    """3 seeds of a rule beside 2 of the baseline: the numbers, no verdict (the smaller count
    decides)."""
    from otshare.experiments.report.judge import protection_of

    rule, base = np.full((3, 2), 0.9), np.full((2, 2), 0.1)
    p = protection_of("ot", rule, base, None, ["a", "b"])
    assert p.verdict == "not computed (2 seeds; a verdict needs at least 3)"
    assert p.tasks_shown_not_hurt is None and np.isnan(p.per_task[0].low)
    assert protection_of("ot", rule, np.full((3, 2), 0.1), None, ["a", "b"]).verdict == "protects"
