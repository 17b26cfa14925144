"""Train-side bad inputs through the command line: each is one ``otshare: error:`` line, exit 2,
nothing written; and ``otshare evaluate`` on a trained run."""

import json

import pytest

from otshare.cli import main

ROOMS = ["--tasks", "OTShare/Room-Left-v0", "OTShare/Room-Right-v0"]


def _error(capsys, argv) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("otshare: error: "), err
    return lines[0]


@pytest.mark.parametrize("argv, message", [
    (["train", "--sac.buffer-size", "0"], "SACConfig.buffer_size must be > 0, got 0"),
    (["train", "--ot.max-weight", "-1"], "max_weight must be > 0, got -1.0"),
    (["compare", *ROOMS, "--ppo.num-steps", "0"], "PPOConfig.num_steps must be > 0"),
    (["train", *ROOMS, "--learner", "minigrid-nstep", "--total-steps", "4000"],
     "no update would happen: sac's learning_starts (5000 random steps first, then"),
    (["train", "--groups", "0+"], "has an empty entry"),
    (["train", *ROOMS, "OTShare/EmptyRoom-TopLeft-v0", "--learner", "minigrid-dqn", "--total-steps",
      "100000"], "total_steps // tasks (33333) must be a multiple of dqn's num_envs (8)"),
    (["train", "--dqn.num-envs", "4", "--algo", "dqn", "--eval-every", "1001"],
     "eval_every (1001) must be a multiple of dqn's num_envs (4)"),
    (["compare", *ROOMS, "--sac.num-envs", "0"], "SACConfig.num_envs must be > 0, got 0"),
    (["train", "--algo", "ppo", "--sharing", "full"], "ppo trains each task alone"),
    (["train", "--preset", "tiny", "--config-file", "x.json"],
     "--preset and --config-file both give the defaults"),
])
def test_bad_train_values_are_one_line_errors_naming_the_field(argv, message, capsys, tmp_path,
                                                               monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _error(capsys, argv + ["--out", str(tmp_path / "run")] if argv[0] == "train" else argv)
    assert message in line and "__tyro" not in line
    assert not (tmp_path / "run").exists() and not (tmp_path / "runs").exists()


def test_a_learner_that_trains_alone_defaults_to_no_sharing(capsys, tmp_path):
    saved = tmp_path / "c.json"
    assert main(["train", "--algo", "ppo", "--save-config", str(saved)]) == 0
    config = json.loads(saved.read_text())
    assert config["algo"] == "ppo" and config["sharing"] == "none"


def test_odd_settings_warn_on_stderr(capsys, tmp_path):
    saved = tmp_path / "c.json"
    assert main(["train", "--tasks", "OTShare/Room-Left-v0", "OTShare/Room-Left-v0",
                 "--save-config", str(saved)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("otshare: error: task 'OTShare/Room-Left-v0' is listed more than once")
    assert main(["train", "--tasks", "OTShare/Room-Left-v0", "--save-config", str(saved)]) == 0
    assert "one task and rule 'full': there is no other task" in capsys.readouterr().err
    assert main(["train", "--sac.batch-size", "5000", "--sac.buffer-size", "500",
                 "--save-config", str(saved)]) == 0
    assert "otshare: warning: sac's batch_size (5000) is larger than its buffer_size (500)" in (
        capsys.readouterr().err)


@pytest.mark.slow
def test_quiet_training_prints_nothing_and_evaluate_scores_the_run(capsys, tmp_path):
    run = tmp_path / "run"
    assert main(["train", "--preset", "tiny", "--out", str(run), "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    assert main(["evaluate", str(run), "--episodes", "2", "--greedy", "--json",
                 "--render", str(tmp_path / "gifs")]) == 0
    scores = json.loads(capsys.readouterr().out)
    assert [s["task_index"] for s in scores] == [0, 1]
    for s in scores:
        assert s["episodes"] == 2 and 0.0 <= s["mean_return"] <= 1.0 and s["success"] in (0, .5, 1)
        assert (tmp_path / "gifs" / f"task{s['task_index']}.gif").stat().st_size > 0
    # the same greedy policy on the same seeded episodes: the same returns
    assert main(["evaluate", str(run), "--task", "1", "--episodes", "2", "--greedy",
                 "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again[0]["mean_return"] == scores[1]["mean_return"]
    line = _error(capsys, ["evaluate", str(run), "--task", "OTShare/Nope-v0"])
    assert "is not a task of this run" in line
    line = _error(capsys, ["evaluate", str(tmp_path / "nothing")])
    assert "is not a run directory" in line


@pytest.mark.slow
def test_a_ppo_run_shows_what_it_does_task_by_task(capsys, tmp_path):
    assert main(["train", "--algo", "ppo", "--tasks", "OTShare/Room-Left-v0",
                 "OTShare/Room-Right-v0", "--total-steps", "256", "--ppo.num-steps", "64",
                 "--out", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert "otshare train: 2 tasks (Room-Left-v0, Room-Right-v0); no sharing; PPO" in err
    assert err.index("task 1 of 2, OTShare/Room-Left-v0: training 128 steps") < err.index(
        "task 2 of 2, OTShare/Room-Right-v0: training 128 steps")
    assert "OTShare/Room-Right-v0: eval return" in err
