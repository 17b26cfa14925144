"""Folders written by an earlier version, whose config.json lacks a field added since, still
continue: the saved config is read as this version reads it (the new field at its default)."""

import dataclasses
import json

import pytest

from otshare.agents.config import SACConfig
from otshare.config import TrainConfig, config_json
from otshare.experiments.comparison import shared_settings
from otshare.experiments.runner import run_one

CFG = TrainConfig(tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"), total_steps=120,
                  eval_every=30, eval_episodes=1,
                  sac=SACConfig(buffer_size=100, batch_size=8, learning_starts=20))


def test_a_base_config_without_a_later_field_is_the_same_comparison():
    stored = config_json(CFG)
    older = {k: v for k, v in stored.items() if k != "cds"}  # cds arrived in a later version
    assert shared_settings(older) == shared_settings(stored)
    other = dict(stored, total_steps=240)
    assert shared_settings(other) != shared_settings(stored)


@pytest.mark.slow
def test_an_interrupted_run_of_an_earlier_version_is_continued(tmp_path):
    from otshare.train import train
    from otshare.train.run_dir import RunPaths

    root = tmp_path / "run"
    train(CFG, root, progress=False)
    paths = RunPaths(root)
    paths.done.unlink()  # interrupted before its end
    saved = json.loads(paths.config.read_text())
    del saved["cds"]  # written before the field existed
    paths.config.write_text(json.dumps(saved))
    out = run_one("old", config_json(CFG), str(root))
    assert out["status"] == "done" and out["resumed"], out
    changed = dict(config_json(CFG), total_steps=240)
    paths.done.unlink()
    out = run_one("old", changed, str(root))
    assert out["status"] == "failed" and "holds a run with a different config" in out["error"]


def test_a_comparison_of_a_suite_before_its_learner_changed_is_continued_by_name():
    from otshare.agents.settings import LEARNER_SETTINGS
    from otshare.experiments.comparison import learner_that_continues
    from otshare.experiments.suites import get_suite

    base = get_suite("rooms").train_config()  # sac-stable since 2026-12-18
    made_with_thesis = config_json(dataclasses.replace(base, sac=SACConfig()))
    assert learner_that_continues(made_with_thesis, base) == "thesis"
    assert learner_that_continues(config_json(base), base) is None  # nothing to add
    other_budget = config_json(dataclasses.replace(base, sac=SACConfig(), total_steps=6000))
    assert learner_that_continues(other_budget, base) is None  # not a learner's difference
    mt3 = get_suite("mt3").train_config()  # minigrid-al since 2026-12-21
    made_with_dqn = config_json(LEARNER_SETTINGS["minigrid-dqn"].apply(mt3))
    assert learner_that_continues(made_with_dqn, mt3) == "minigrid-dqn"


def test_the_main_job_on_a_folder_made_with_thesis_names_the_flag_that_continues_it(
        tmp_path, otshare):
    from otshare.experiments.comparison import make_plan, parse_arms
    from otshare.experiments.suites import get_suite

    old = dataclasses.replace(get_suite("rooms").train_config(), sac=SACConfig())
    out = tmp_path / "compare-rooms"
    out.mkdir()
    plan = make_plan(old, parse_arms("none,full,ot"), [0, 1, 2], "rooms", False)
    (out / "compare.json").write_text(json.dumps(plan))
    before = sorted(p.name for p in out.iterdir())
    r = otshare("compare", "--suite", "rooms", "--rules", "none,full,ot", "--seeds", "3",
                "--out", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "made with the learner setting 'thesis'; add --learner thesis to continue it" in r.stderr
    assert sorted(p.name for p in out.iterdir()) == before
