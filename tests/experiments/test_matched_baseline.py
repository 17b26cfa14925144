"""Sharing judged against as many updates: the matched baseline ``none-Mx`` (its runs, its name
in the records) and the verdicts that take it into account, on hand-made runs (no training)."""

import json

import numpy as np
import pytest

from otshare import checks
from otshare.config import TrainConfig
from otshare.experiments.comparison import (
    Arm,
    arm_of,
    compare_specs,
    matched_arm,
    parse_arms,
    with_matched,
)
from otshare.experiments.report.compare import build_compare_report

ROOMS = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
FOUR = ROOMS + ("OTShare/EmptyRoom-TopLeft-v0", "OTShare/EmptyRoom-TopLeft-v0:size=8")


def test_the_matched_baseline_makes_as_many_updates_as_a_sharing_round():
    two = TrainConfig(tasks=ROOMS)
    assert two.partners == 1 and matched_arm(two) == Arm("none", updates=2)
    four = TrainConfig(tasks=FOUR, share_with="all")
    assert four.partners == 3 and matched_arm(four).name == "none-4x"
    assert TrainConfig(tasks=FOUR).partners == 1  # one random partner per round


def test_compare_adds_it_beside_none_only_when_a_rule_shares():
    base = TrainConfig(tasks=ROOMS)
    assert [a.name for a in with_matched(parse_arms("none,full,ot"), base)] == [
        "none", "none-2x", "full", "ot"]
    assert [a.name for a in with_matched(parse_arms("full,ot"), base)] == ["full", "ot"]
    assert [a.name for a in with_matched(parse_arms("none"), base)] == ["none"]
    # a user's own none-Mx is kept, and no second one is added
    assert [a.name for a in with_matched(parse_arms("none,none-3x,full"), base)] == [
        "none", "none-3x", "full"]


def test_its_runs_make_M_times_the_updates_and_are_told_apart_by_their_config(tmp_path):
    from otshare.agents.settings import learner_setting

    base = learner_setting("minigrid-al").apply(TrainConfig(tasks=ROOMS))  # gradient_steps 1
    specs = compare_specs(base, parse_arms("none,none-2x,full"), [0], tmp_path)
    by_name = {s.name: s.config for s in specs}
    assert [by_name[n].dqn.gradient_steps for n in ("none-s0", "none-2x-s0", "full-s0")] == [
        1, 2, 1]
    assert by_name["none-2x-s0"].sharing == "none"
    stored = json.loads(json.dumps(checks_free(base)))
    for name, cfg in by_name.items():
        assert arm_of(checks_free(cfg), stored).name == name.removesuffix("-s0")
    assert arm_of(checks_free(by_name["none-2x-s0"])).name == "none"  # no base: no multiple
    with pytest.raises(ValueError, match="needs M >= 2"):
        parse_arms("none-1x")


def checks_free(config):
    from otshare.config import config_json

    return config_json(config)


# --------------------------------------------------------------------------- verdicts
TASKS = ("A-v0", "B-v0")
SEEDS = range(5)


def _comparison(tmp_path, write_run, levels: dict[str, float], noise: dict | None = None,
                **base_kw):
    """A comparison of hand-made runs: each arm's return is ``levels[arm] + noise[arm] * s``
    (``noise`` 0.01 unless given) at every evaluation of both tasks for seed ``s``; ``none-2x``
    is none with twice the base's updates."""
    noise = {arm: 0.01 for arm in levels} | (noise or {})
    base = checks.unchecked(TrainConfig, tasks=TASKS, total_steps=200, **base_kw)
    (tmp_path / "compare.json").write_text(json.dumps(
        {"kind": "compare", "suite": None, "quick": False, "tasks": list(TASKS), "groups": [],
         "arms": list(levels), "seeds": list(SEEDS), "base": checks_free(base)}))
    for arm, level in levels.items():
        rule = "none" if arm.startswith("none") else arm
        sac = base.sac if arm != "none-2x" else checks.unchecked(
            type(base.sac), gradient_steps=2)
        for seed in SEEDS:
            cfg = checks.unchecked(TrainConfig, tasks=TASKS, sharing=rule, seed=seed,
                                   total_steps=200, sac=sac, **base_kw)
            metrics = [{"task": t, "task_index": i, "agent_step": s, "total_step": 2 * s,
                        "eval_return": level + noise[arm] * seed, "wall_time_s": 1.0}
                       for s in (25, 50, 75, 100) for i, t in enumerate(TASKS)]
            write_run(tmp_path / "runs" / f"{arm}-s{seed}", cfg, metrics, sharing=[])
    text = build_compare_report(tmp_path).read_text()
    return text, json.loads((tmp_path / "compare.json").read_text())["results"]


def test_a_gain_that_as_many_updates_match_is_not_called_help(tmp_path, write_run):
    text, res = _comparison(tmp_path, write_run, {"none": 0.3, "none-2x": 0.55, "full": 0.55})
    assert set(res["arms"]) == {"none", "none-2x", "full"}
    assert res["alone"]["full"]["verdict"] == "gains only by its extra updates"
    assert res["alone"]["full"]["stronger_baseline"] == "none-2x"
    verdict = res["pairs"]["none - full"]["verdict"]
    assert verdict.startswith("full > none, not beyond as many own-data updates")
    assert "full - none-2x: full ~ none-2x" in verdict
    assert res["baseline"] == "none-2x"  # the protection table's reference
    assert "| 0: A-v0 - none-2x | 1: B-v0 - none-2x |" in text


def test_a_gain_beyond_both_baselines_is_help(tmp_path, write_run):
    _, res = _comparison(tmp_path, write_run, {"none": 0.3, "none-2x": 0.2, "full": 0.6})
    assert res["alone"]["full"]["verdict"] == "helps"
    assert res["pairs"]["none - full"]["verdict"] == "full > none"
    assert res["baseline"] == "none"  # the extra updates hurt: none is the stronger


def test_above_the_stronger_none_is_help_though_a_noisy_weaker_matched_baseline_is_not_beaten(
        tmp_path, write_run):
    """The extra updates do worse and their seeds spread widely: the rule is judged against
    none, the stronger baseline, and its gain over none is not rewritten as extra updates."""
    _, res = _comparison(tmp_path, write_run, {"none": 0.5, "none-2x": 0.0, "full": 0.55},
                         noise={"none": 0.0, "full": 0.0, "none-2x": 0.22})
    assert res["alone"]["full"]["stronger_baseline"] == "none"
    assert res["alone"]["full"]["vs_matched"]["low"] < 0  # not shown above none-2x
    assert res["alone"]["full"]["verdict"] == "helps"
    assert res["pairs"]["none - full"]["verdict"] == "full > none"


def test_with_mixed_updates_none_is_the_matched_baseline(tmp_path, write_run):
    text, res = _comparison(tmp_path, write_run, {"none": 0.3, "full": 0.6},
                            share_update="mixed")
    assert res["alone"]["full"]["verdict"] == "helps"  # nothing left unchecked
    assert "so none is the matched baseline" in text and "no matched baseline was run" not in text


def test_the_pair_and_alone_tables_give_one_interval_per_difference(tmp_path, write_run):
    _, res = _comparison(tmp_path, write_run, {"none": 0.3, "none-2x": 0.5, "full": 0.45},
                         noise={"full": 0.05})
    pair, alone = res["pairs"]["none - full"]["ci"], res["alone"]["full"]["vs_none"]
    assert (alone["estimate"], alone["low"], alone["high"]) == pytest.approx(
        (-pair["estimate"], -pair["high"], -pair["low"]))


def test_below_the_stronger_baseline_is_behind_training_alone(tmp_path, write_run):
    _, res = _comparison(tmp_path, write_run, {"none": 0.3, "none-2x": 0.7, "full": 0.5})
    assert res["alone"]["full"]["verdict"] == "behind training alone"
    assert res["protection"]["full"]["verdict"].startswith("hurts")


def test_without_a_matched_baseline_the_verdict_says_it_was_not_checked(tmp_path, write_run):
    text, res = _comparison(tmp_path, write_run, {"none": 0.3, "full": 0.6})
    assert res["alone"]["full"]["verdict"] == \
        "helps (not checked against as many own-data updates)"
    assert "no matched baseline was run" in text


def test_the_summary_prints_no_bare_gain_over_none(tmp_path, write_run, otshare):
    _comparison(tmp_path, write_run, {"none": 0.3, "none-2x": 0.55, "full": 0.55})
    proc = otshare.python("-c", "import sys; from pathlib import Path; "
                          "from otshare.cli import _print_compare; "
                          f"_print_compare(Path({str(tmp_path / 'compare.md')!r}))")
    assert proc.returncode == 0, proc.stderr
    out = " ".join(proc.stdout.split())
    assert "none-2x" in out and "not beyond as many own-data updates" in out
    assert "none - full: full > none;" not in out and not out.endswith("full > none")
    assert "against training alone: full: gains only by its extra updates" in out


def test_field_statistics_are_in_the_report(tmp_path, write_run):
    from otshare.experiments import aggregate as agg

    text, res = _comparison(tmp_path, write_run, {"none": 0.3, "none-2x": 0.55, "full": 0.55})
    auc = np.array(res["arms"]["full"]["auc_per_run"])
    assert res["arms"]["full"]["auc_iqm"]["estimate"] == pytest.approx(agg.iqm(auc))
    none = np.array(res["arms"]["none"]["auc_per_run"])
    assert res["improvement"]["none - full"]["estimate"] == pytest.approx(0.0)  # never above
    assert res["improvement"]["none-2x - full"]["estimate"] == pytest.approx(
        agg.probability_of_improvement(np.array(res["arms"]["none-2x"]["auc_per_run"]), auc))
    assert agg.probability_of_improvement(auc, none) == 1.0
    assert (tmp_path / "figures" / "performance_profiles.png").stat().st_size > 5000
    assert "probability of improvement on the AUC" in text and "AUC, IQM" in text
