"""scripts/merge_compare.py: the verdicts of arms run in two invocations of one comparison plan,
from their compare.json files alone, must be the report's own verdicts."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("merge_compare", ROOT / "scripts" / "merge_compare.py")
merge = importlib.util.module_from_spec(spec)
spec.loader.exec_module(merge)


def _compare_dir(tmp_path, write_run, name, arms_scores, tasks=("A-v0", "B-v0")):
    """A comparison folder with one finished run per (arm, seed), reported; each task's eval
    return is constant over the run (so it is the run's AUC of that task)."""
    from otshare import checks
    from otshare.config import TrainConfig
    from otshare.experiments.report.compare import build_compare_report

    root = tmp_path / name
    seeds = len(next(iter(arms_scores.values())))
    (root / "runs").mkdir(parents=True)
    (root / "compare.json").write_text(json.dumps(
        {"kind": "compare", "suite": None, "quick": False, "tasks": list(tasks), "groups": [],
         "arms": list(arms_scores), "seeds": list(range(seeds)), "base": {"total_steps": 40}}))
    for rule, runs in arms_scores.items():
        for seed, levels in enumerate(runs):
            cfg = checks.unchecked(TrainConfig, tasks=tasks, sharing=rule, seed=seed,
                                   total_steps=20 * len(tasks))
            metrics = [{"task": t, "task_index": i, "agent_step": s, "total_step": s * 2,
                        "eval_return": levels[i], "wall_time_s": 1.0}
                       for s in (5, 10, 15, 20) for i, t in enumerate(tasks)]
            write_run(root / "runs" / f"{rule}-s{seed}", cfg, metrics, sharing=[])
    build_compare_report(root)
    return root / "compare.json"


NONE = [(0.5, 0.2), (0.6, 0.3), (0.7, 0.1)]
FULL = [(0.1, 0.5), (0.2, 0.4), (0.15, 0.45)]  # hurts task A
CDS = [(0.55, 0.25), (0.65, 0.2), (0.6, 0.3)]


def test_merged_verdicts_are_the_reports_own(tmp_path, write_run):
    whole_json = _compare_dir(tmp_path, write_run, "whole",
                              {"none": NONE, "full": FULL, "cds": CDS})
    whole = json.loads(whole_json.read_text())
    assert "| full | " in (whole_json.parent / "compare.md").read_text().split(
        "gap to the best arm")[1]  # the report's table of it
    a = _compare_dir(tmp_path, write_run, "first", {"none": NONE, "full": FULL})
    b = _compare_dir(tmp_path, write_run, "later", {"cds": CDS})
    out = tmp_path / "merged.json"
    merge.main([str(a), str(b), "--out", str(out)])
    merged = json.loads(out.read_text())
    want = whole["results"]
    assert merged["pairs"] == want["pairs"]
    assert merged["protection"]["full"]["verdict"].startswith("hurts A")  # the design works
    for rule in ("full", "cds"):
        assert merged["protection"][rule]["per_task"] == want["protection"][rule]["per_task"]
        assert merged["protection"][rule]["verdict"] == want["protection"][rule]["verdict"]
    assert merged["protection"]["full"]["gain_over_full"] is None
    assert merged["protection"]["cds"]["gain_over_full"] == \
        want["protection"]["cds"]["gain_over_full"]
    assert merged["protection"]["cds"]["gain_verdict"] == "cds > full"
    assert np.isclose(merged["arms"]["cds"]["estimate"], want["arms"]["cds"]["auc"]["estimate"])
    # the gap to the best arm: cds (mean 0.425) is the best of the three, in both
    assert merged["best"] == want["best"] == "cds"
    assert merged["to_best"] == want["to_best"]
    assert merged["to_best"]["cds"] == {"estimate": 0.0, "low": 0.0, "high": 0.0}
    assert merged["to_best"]["none"] == want["pairs"]["none - cds"]["ci"]
    assert merged["to_best"]["full"] == want["pairs"]["full - cds"]["ci"]


def test_it_refuses_plans_that_differ(tmp_path, write_run, capsys):
    a = _compare_dir(tmp_path, write_run, "first", {"none": NONE})
    b = _compare_dir(tmp_path, write_run, "later", {"cds": CDS}, tasks=("A-v0", "C-v0"))
    with pytest.raises(SystemExit, match="differ in tasks"):
        merge.main([str(a), str(b)])


def test_a_setting_added_later_counts_only_if_it_is_off_its_default():
    from otshare.config import TrainConfig, config_json

    new = {"tasks": ["A-v0"], "seeds": [0], "base": config_json(TrainConfig())}
    old = json.loads(json.dumps(new))
    del old["base"]["sac"]["n_step"]  # an older plan, before sac had n_step
    assert merge.same_plan(old, new) == []
    new["base"]["sac"]["n_step"] = 3  # a run made with a setting the older version did not have
    assert merge.same_plan(old, new) == ["base.sac.n_step"]
    new["base"]["sac"]["n_step"] = old["base"]["sac"]["n_step"] = 1
    new["base"]["total_steps"] = 7
    assert merge.same_plan(old, new) == ["base.total_steps"]
    new["base"]["total_steps"] = old["base"]["total_steps"]
    new["base"]["sharing"], new["base"]["align"] = "cds", {"floor": 0.5}  # the arm's own
    assert merge.same_plan(old, new) == []


def test_an_allowed_difference_sets_two_plans_side_by_side_with_renamed_arms(tmp_path, write_run):
    from otshare.experiments.report.compare import pair_of

    a = _compare_dir(tmp_path, write_run, "first", {"none": NONE, "full": FULL})
    b = _compare_dir(tmp_path, write_run, "later", {"none": CDS})
    plan = json.loads(b.read_text())
    plan["base"]["total_steps"] = 41  # e.g. another learner setting
    b.write_text(json.dumps(plan))
    with pytest.raises(SystemExit, match="differ in base.total_steps"):
        merge.main([str(a), str(b)])
    out = tmp_path / "merged.json"
    merge.main([str(a), str(b), "--allow", "base.total_steps", "--suffix=-b", "--out", str(out)])
    merged = json.loads(out.read_text())
    assert merged["differences"] == ["base.total_steps"] and set(merged["arms"]) == {
        "none", "full", "none-b"}
    d, v = pair_of(np.array(NONE), np.array(CDS), "none", "none-b")
    assert merged["pairs"]["none - none-b"] == {"ci": d.__dict__, "verdict": v}
    # the protection table is against the first plan's none
    assert merged["protection"]["none-b"]["per_task"][1]["estimate"] == pytest.approx(
        np.mean([c[1] - n[1] for c, n in zip(CDS, NONE)]))


def test_a_suffix_per_later_plan_renames_only_that_plans_arms(tmp_path, write_run):
    a = _compare_dir(tmp_path, write_run, "first", {"none": NONE})
    b = _compare_dir(tmp_path, write_run, "second", {"full": FULL})
    c = _compare_dir(tmp_path, write_run, "third", {"full": CDS})  # the same rule again
    with pytest.raises(SystemExit, match="arm full is in more than one"):
        merge.main([str(a), str(b), str(c)])
    with pytest.raises(SystemExit, match="3 --suffix values for 2 later plans"):
        merge.main([str(a), str(b), str(c), "--suffix=x", "--suffix=y", "--suffix=z"])
    out = tmp_path / "merged.json"
    merge.main([str(a), str(b), str(c), "--suffix=", "--suffix=@8", "--out", str(out)])
    merged = json.loads(out.read_text())
    assert merged["suffixes"] == ["", "", "@8"]
    assert set(merged["arms"]) == {"none", "full", "full@8"}
    assert merged["arms"]["full@8"]["estimate"] == pytest.approx(
        np.mean([np.mean(x) for x in CDS]))


def test_a_matched_baseline_run_apart_judges_the_sharing_rules(tmp_path, write_run):
    """none at twice the updates, run into its own folder (as --rules none --sac.gradient-steps
    2) and renamed none-2x: the merge judges full against it as the report does, and takes the
    protection table against the stronger of the two baselines."""
    a = _compare_dir(tmp_path, write_run, "first", {"none": NONE, "full": CDS})
    stronger = [(x + 0.3, y + 0.3) for x, y in NONE]  # the extra updates help more than full
    b = _compare_dir(tmp_path, write_run, "matched", {"none": stronger})
    for path, steps in ((a, 1), (b, 2)):
        plan = json.loads(path.read_text())
        plan["base"]["sac"] = {"gradient_steps": steps}
        path.write_text(json.dumps(plan))
    out = tmp_path / "merged.json"
    merge.main([str(a), str(b), "--allow", "base.sac.gradient_steps", "--suffix=-2x", "--out",
                str(out)])
    merged = json.loads(out.read_text())
    assert merged["matched"] == "none-2x" and merged["baseline"] == "none-2x"
    assert merged["alone"]["full"]["verdict"] == "behind training alone"
    assert set(merged["protection"]) == {"full"}  # the baselines are not rows
    assert merged["protection"]["full"]["per_task"][0]["estimate"] == pytest.approx(
        np.mean([c[0] - s[0] for c, s in zip(CDS, stronger)]))
    assert merged["improvement"]["none - full"]["estimate"] == pytest.approx(
        merge.agg.probability_of_improvement(np.array(NONE), np.array(CDS)))
