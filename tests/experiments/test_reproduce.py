"""The experiment definitions (no training)."""

import pytest

from otshare.experiments import reproduce as R
from otshare.experiments.sweep import SWEEP_FILE
from otshare.experiments.thesis_setup import THESIS_PPO_SEEDS


def test_full_experiments_follow_the_thesis(tmp_path):
    ppo = R.experiment_specs("ppo-corner", tmp_path)
    assert len(ppo) == 15  # 3 rooms x 5 seeds, Table 4.3
    assert {s.config.seed for s in ppo} == set(THESIS_PPO_SEEDS)
    assert all(s.config.algo == "ppo" and s.config.total_steps == 100_000
               and s.config.eval_episodes == 100 for s in ppo)
    lr = R.experiment_specs("left-right", tmp_path)
    assert len(lr) == 6 and {s.config.sharing for s in lr} == {"none", "full", "ot"}
    mc = R.experiment_specs("multicolor", tmp_path)
    assert len(mc) == 36  # 3 agent counts x 3 setups x 4 seeds
    assert {len(s.config.tasks) for s in mc} == {2, 4, 6}
    assert all(s.config.total_steps == 100_000 for s in mc)
    assert R.experiment_specs("toy", tmp_path) == []
    assert not any(s.name.startswith("quick") for s in ppo + lr + mc)
    assert len({s.run_dir for s in ppo + lr + mc}) == 57


def test_quick_is_labelled_and_smaller(tmp_path):
    for name in R.EXPERIMENTS:
        full = R.experiment_specs(name, tmp_path)
        quick = R.experiment_specs(name, tmp_path, quick=True)
        assert all(s.name.startswith("quick-") and s.run_dir.name.startswith("quick-")
                   for s in quick)
        assert sum(s.config.total_steps for s in quick) < sum(s.config.total_steps for s in full) or not full


def test_unknown_experiment(tmp_path):
    with pytest.raises(ValueError, match="unknown experiment 'nope'"):
        R.experiment_specs("nope", tmp_path)
    with pytest.raises(ValueError, match="choose from toy, ppo-corner, left-right, multicolor"):
        R.reproduce(tmp_path, only="nope")


def test_reproduce_toy_only_builds_a_report(tmp_path):
    path = R.reproduce(tmp_path, only="toy", progress=False)
    text = path.read_text()
    assert "Table 4.1" in text and "3.2000" in text
    assert "## Left and right rooms" not in text  # not requested: left out
    with pytest.raises(ValueError, match="holds a full reproduction"):
        R.reproduce(tmp_path, quick=True, only="toy")


def test_an_interrupted_invocation_keeps_the_first_start_and_is_counted(tmp_path):
    import json

    # what a sweep killed mid-way leaves: its record with "finished": None
    (tmp_path / SWEEP_FILE).write_text(json.dumps(
        {"quick": False, "experiments": ["toy"], "started": "2026-01-01T00:00:00+0000",
         "finished": None, "command": ["otshare", "reproduce"]}))
    path = R.reproduce(tmp_path, only="toy", progress=False)
    sweep = json.loads((tmp_path / SWEEP_FILE).read_text())
    assert sweep["first_started"] == "2026-01-01T00:00:00+0000"
    assert sweep["interrupted_invocations"] == 1 and sweep["invocations"] == 1
    assert "1 interrupted one(s)" in path.read_text()
    R.reproduce(tmp_path, only="toy", progress=False)  # a clean second run adds no interruption
    sweep = json.loads((tmp_path / SWEEP_FILE).read_text())
    assert sweep["interrupted_invocations"] == 1 and sweep["invocations"] == 2
    assert sweep["first_started"] == "2026-01-01T00:00:00+0000"
