"""Folders written by an earlier version, whose config.json lacks a field added since, still
continue: the saved config is read as this version reads it (the new field at its default)."""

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
