"""scripts/protection_summary.py: a moonshot across suites, from merged verdicts."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("protection_summary",
                                              ROOT / "scripts" / "protection_summary.py")
summary = importlib.util.module_from_spec(spec)
spec.loader.exec_module(summary)


def _merged(aucs: dict[str, float], verdicts: dict[str, str], tasks=("a", "b")) -> dict:
    """The fields of merge_compare.py's JSON that the summary reads."""
    ci = lambda x: {"estimate": x, "low": x - 0.01, "high": x + 0.01}  # noqa: E731
    return {"tasks": list(tasks), "arms": {k: ci(v) for k, v in aucs.items()},
            "protection": {k: {"verdict": v, "tasks_shown_not_hurt": 1}
                           for k, v in verdicts.items()}}


def test_a_rule_meets_the_moonshot_only_if_it_hurts_no_task_and_is_near_the_best_baseline():
    cells = summary.suite_cells(_merged(
        {"none": 0.70, "full": 0.80, "near": 0.785, "far": 0.775, "hurting": 0.90,
         "unshown": 0.80},
        {"full": "protects", "near": "protects", "far": "protects", "hurting": "hurts a",
         "unshown": "no task shown hurt (1 of 2 shown not hurt)"}))
    assert cells["near"]["meets"] and abs(cells["near"]["gap"] + 0.015) < 1e-12
    assert not cells["far"]["meets"]  # protects, but 0.025 behind full
    assert not cells["hurting"]["meets"] and not cells["hurting"]["hurts_none"]
    assert cells["full"]["meets"] and not cells["none"]["meets"]  # none 0.10 behind full
    # no task shown hurt meets the target as it was set, but it is not protection
    assert cells["unshown"]["meets"] and not cells["unshown"]["protects"]
    few = summary.suite_cells(_merged({"none": 0.7, "ot": 0.8},
                                      {"ot": "not computed (2 seeds; a verdict needs at least 3)"}))
    assert not few["ot"]["meets"] and not few["ot"]["hurts_none"]  # nothing was shown


def test_the_matched_baseline_is_a_baseline_and_can_be_the_best():
    merged = _merged({"none": 0.70, "none-2x": 0.85, "full": 0.80, "ot": 0.81},
                     {"full": "protects", "ot": "protects"})
    merged["matched"] = "none-2x"
    cells = summary.suite_cells(merged)
    assert cells["none-2x"]["verdict"] == "baseline" and cells["none-2x"]["meets"]
    assert not cells["full"]["meets"]  # 0.05 behind as many own-data updates
    assert abs(cells["ot"]["gap"] + 0.04) < 1e-12


def test_the_better_baseline_can_be_none():
    cells = summary.suite_cells(_merged({"none": 0.90, "full": 0.85, "ot": 0.89},
                                        {"full": "protects", "ot": "protects"}))
    assert not cells["full"]["meets"]  # full protects but is 0.05 behind none
    assert cells["ot"]["meets"] and cells["none"]["meets"]


def test_across_suites_a_rule_is_met_missed_or_open(tmp_path, capsys):
    one = _merged({"none": 0.7, "full": 0.8, "ot": 0.79, "align": 0.7},
                  {"full": "protects", "ot": "protects", "align": "protects"})
    two = _merged({"none": 0.7, "full": 0.8, "ot": 0.79},
                  {"full": "protects", "ot": "hurts b"})
    files = []
    for name, doc in (("s1", one), ("s2", two)):
        (tmp_path / f"{name}.json").write_text(json.dumps(doc))
        files.append(f"{name}={tmp_path / name}.json")
    out = tmp_path / "summary.json"
    assert summary.main(files + ["--out", str(out)]) == 0
    verdicts = json.loads(out.read_text())["moonshot"]
    assert verdicts == {"none": "missed on s1, s2", "full": "met", "ot": "missed on s2",
                        "align": "missed on s1"}
    one["arms"]["align"]["estimate"] = 0.79
    (tmp_path / "s1.json").write_text(json.dumps(one))
    summary.main(files)
    assert "| align | protects (1/2), -0.010: yes | not run | open (not run on s2) |" \
        in capsys.readouterr().out


def test_bad_arguments_name_the_fix(tmp_path):
    with pytest.raises(SystemExit, match="not NAME=merged.json"):
        summary.main(["swap"])
    (tmp_path / "c.json").write_text(json.dumps({"arms": {}}))
    with pytest.raises(SystemExit, match="merge_compare.py A/compare.json"):
        summary.main([f"x={tmp_path / 'c.json'}"])


def _ci(estimate, low, high):
    return {"estimate": estimate, "low": low, "high": high}


def test_the_gap_to_a_suites_best_arm_takes_the_merged_interval_and_counts_the_baselines(
        tmp_path, capsys):
    # none-2x is the best arm of s1: a sharing rule is judged against it, not against full
    s1 = _merged({"none": 0.70, "none-2x": 0.85, "full": 0.80, "cds": 0.84},
                 {"full": "protects", "cds": "protects"})
    s1["pairs"] = {"none-2x - full": {"ci": _ci(0.05, 0.01, 0.09)},
                   "cds - none-2x": {"ci": _ci(-0.01, -0.03, 0.01)},
                   "none - none-2x": {"ci": _ci(-0.15, -0.2, -0.1)}}
    s2 = _merged({"none": 0.70, "full": 0.80, "cds": 0.77},
                 {"full": "protects", "cds": "protects"})
    s2["pairs"] = {"full - cds": {"ci": _ci(0.03, 0.0, 0.06)},
                   "none - full": {"ci": _ci(-0.1, -0.12, -0.08)}}
    best, gaps = summary.suite_gaps(s1)
    assert best == "none-2x"
    assert gaps["full"].__dict__ == _ci(-0.05, -0.09, -0.01)  # the stored pair, negated
    assert gaps["cds"].__dict__ == _ci(-0.01, -0.03, 0.01)
    assert gaps["none-2x"].__dict__ == _ci(0.0, 0.0, 0.0)
    files = []
    for name, doc in (("s1", s1), ("s2", s2)):
        (tmp_path / f"{name}.json").write_text(json.dumps(doc))
        files.append(f"{name}={tmp_path / name}.json")
    out = tmp_path / "summary.json"
    summary.main(files + ["--out", str(out)])
    written = json.loads(out.read_text())
    assert written["best"] == {"s1": "none-2x", "s2": "full"}
    # full's worst is s1 (0.05 behind as many own-data updates), cds's is s2 (0.03 behind full)
    assert written["worst_gap"]["full"]["suite"] == "s1"
    assert written["worst_gap"]["cds"] == {"suite": "s2", "gap": _ci(-0.03, -0.06, 0.0),
                                          "not_run": []}
    assert "| cds | -0.010 [-0.030, 0.010] | -0.030 [-0.060, 0.000] | -0.030 (s2) |" \
        in capsys.readouterr().out


def test_a_rule_not_run_on_a_suite_has_its_worst_gap_over_the_others():
    gaps = {"s1": {"r": summary.agg.CI(-0.02, -0.04, 0.0)}, "s2": {}}
    assert summary.worst_gaps(gaps)["r"]["not_run"] == ["s2"]
