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
