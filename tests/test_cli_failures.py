"""No quiet failures: a folder in use, a run that failed, a report with runs missing, tasks that
do not fit, a damaged checkpoint, a JAX platform that cannot start; and a bug is told apart from
a user's mistake (a traceback for the one, one line for the other, --debug for both)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from otshare import checks
from otshare.cli import main
from otshare.config import TrainConfig, config_json

TWO = ["--tasks", "OTShare/Room-Left-v0", "OTShare/Room-Right-v0"]
TINY = ["--total-steps", "240", "--eval-every", "40", "--eval-episodes", "1",
        "--sac.learning-starts", "20", "--sac.batch-size", "16", "--sac.buffer-size", "200"]


def one_line(proc, needle, status=2):
    err = proc.stderr.strip()
    assert proc.returncode == status, (proc.returncode, proc.stderr[-3000:])
    assert err.splitlines()[-1].startswith("otshare: error:") and "Traceback" not in err, err
    assert needle in err, err


def test_a_folder_in_use_is_refused(tmp_path, otshare):
    from otshare.experiments.comparison import folder_lock

    out = tmp_path / "cmp"
    with folder_lock(out):  # as a first command training into it holds it
        proc = otshare("compare", *TWO, *TINY, "--rules", "none", "--seeds", "1", "--out",
                       str(out))
    one_line(proc, f"{out} is in use: otshare compare (pid {os.getpid()}) is training into it")
    assert sorted(p.name for p in out.iterdir()) == [".compare.lock"]  # no record, no runs


@pytest.mark.slow
def test_a_failed_run_fails_the_command_and_is_named(tmp_path, otshare):
    out = tmp_path / "cmp"
    # a folder of another run where compare's run none-s0 should go: that run cannot go on
    other = checks.unchecked(TrainConfig, tasks=("OTShare/Room-Left-v0",), seed=7)
    (out / "runs" / "none-s0").mkdir(parents=True)
    (out / "runs" / "none-s0" / "config.json").write_text(json.dumps(config_json(other)))
    (out / "runs" / "none-s0" / "metrics.csv").write_text("task\n")
    proc = otshare("compare", *TWO, *TINY, "--rules", "none", "--seeds", "2", "--out", str(out),
                   "--workers", "1")
    one_line(proc, "1 run(s) failed and are not in the report: none-s0 (UserError:", status=1)
    assert str(out / "runs" / "none-s0" / "log.txt") in proc.stderr
    assert "report:" in proc.stdout  # the others' report was still written and shown
    text = (out / "compare.md").read_text()
    assert "**Failed runs**" in text and "none-s0" in text
    # run again with one seed: the report names both commands, and the run still missing
    proc = otshare("compare", *TWO, *TINY, "--rules", "none", "--seeds", "1", "--out", str(out),
                   "--workers", "1")
    assert proc.returncode == 1
    text = (out / "compare.md").read_text()
    assert "- commands, in the order they first ran:" in text
    assert "--seeds 2" in text and "--seeds 1" in text
    plan = json.loads((out / "compare.json").read_text())
    assert [inv["seeds"] for inv in plan["command_history"]] == [[0, 1], [0]]


def test_the_report_names_planned_runs_that_are_missing(tmp_path, write_run):
    from otshare.experiments.report.compare import build_compare_report

    tasks = ("A-v0", "B-v0")
    (tmp_path / "compare.json").write_text(json.dumps(
        {"kind": "compare", "suite": None, "quick": False, "tasks": list(tasks), "groups": [],
         "arms": ["none"], "seeds": [0, 1, 2, 3], "base": {},
         "command_history": [{"command": ["otshare", "compare", "--seeds", "4"]}]}))
    for seed in (0, 1, 3):  # seed 2's folder was deleted
        cfg = checks.unchecked(TrainConfig, tasks=tasks, sharing="none", seed=seed,
                               total_steps=40)
        metrics = [{"task": t, "task_index": i, "agent_step": s, "total_step": 2 * s,
                    "eval_return": 0.1 * seed, "wall_time_s": 1.0}
                   for s in (10, 20) for i, t in enumerate(tasks)]
        write_run(tmp_path / "runs" / f"none-s{seed}", cfg, metrics, sharing=[])
    text = build_compare_report(tmp_path).read_text()
    assert "**Planned runs missing** (1 of the plan's 4" in text and "none-s2" in text
    assert "| none | 3 (0, 1, 3) |" in text  # the seeds it used
    assert "- command: `otshare compare --seeds 4`" in text


def test_train_names_tasks_whose_spaces_differ(tmp_path, otshare):
    out = tmp_path / "run"
    proc = otshare("train", "--tasks", "CartPole-v1", "Acrobot-v1", "--out", str(out))
    one_line(proc, "tasks 'CartPole-v1' and 'Acrobot-v1' have different observation spaces")
    assert not out.exists()


def test_a_task_listed_twice_is_refused_by_compare(tmp_path, otshare):
    out = tmp_path / "cmp"
    proc = otshare("compare", "--tasks", "CartPole-v1", "CartPole-v1", "--out", str(out))
    one_line(proc, "'CartPole-v1' is listed more than once")
    assert not out.exists()


def _without_jax_platform_env():
    return {k: v for k, v in os.environ.items() if k != "JAX_PLATFORMS"}


@pytest.mark.parametrize("command", [["train", "--preset", "tiny"], ["compare", *TWO, *TINY]])
def test_a_jax_platform_that_cannot_start_is_one_line(command, tmp_path):
    out = tmp_path / "x"
    env = dict(_without_jax_platform_env(), JAX_PLATFORMS="cuda")  # no GPU in the test
    proc = subprocess.run([sys.executable, "-m", "otshare.cli", *command, "--out", str(out)],
                          env=env, capture_output=True, text=True, timeout=300, check=False)
    if proc.returncode == 0:
        pytest.skip("this machine has a CUDA device: JAX starts it")
    one_line(proc, "JAX cannot start the platform JAX_PLATFORMS='cuda' asks for")
    assert not out.exists()


@pytest.mark.slow
def test_evaluate_on_a_damaged_checkpoint_is_one_line(tmp_path, otshare):
    run = tmp_path / "run"
    proc = otshare("train", "--preset", "tiny", "--total-steps", "300", "--out", str(run),
                   "--quiet")
    assert proc.returncode == 0, proc.stderr
    data = (run / "checkpoint.msgpack").read_bytes()
    (run / "checkpoint.msgpack").write_bytes(data[:100])
    one_line(otshare("evaluate", str(run)), f"{run / 'checkpoint.msgpack'} is damaged")


# --------------------------------------------------------------------------- bugs and --debug
def _python_bug(args):
    np.stack([np.zeros(2), np.zeros(3)])  # a ValueError from NumPy's Python code: a bug


def _c_bug(args):
    from collections import namedtuple

    from otshare.train.round import mixed_batch

    rows = namedtuple("B", "obs")
    # shapes that do not fit: np.concatenate (C code, no frame of its own) raises in otshare's
    mixed_batch(rows(np.zeros((2, 4))), rows(np.zeros((1, 3, 4))), np.ones((1, 2, 4)))


@pytest.mark.parametrize("bug", [_python_bug, _c_bug])
def test_a_bug_shows_its_traceback_and_says_it_is_one(bug, monkeypatch, capsys):
    from otshare import cli

    monkeypatch.setitem(cli.RUNNERS, cli.Toy, bug)
    assert main(["toy"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert err.strip().splitlines()[-1].startswith("otshare: internal error (ValueError): this "
                                                   "is a bug in otshare")


def test_a_users_mistake_is_one_line_and_debug_shows_its_traceback(capsys, monkeypatch,
                                                                    tmp_path):
    out = str(tmp_path / "never")
    assert main(["train", "--tasks", "Nope-v0", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("otshare: error: unknown task id 'Nope-v0'")
    assert not any("Traceback" in line for line in err)
    with pytest.raises(ValueError, match="unknown task id 'Nope-v0'"):
        main(["--debug", "train", "--tasks", "Nope-v0", "--out", out])
    monkeypatch.setenv("OTSHARE_DEBUG", "1")
    with pytest.raises(ValueError, match="unknown task id 'Nope-v0'"):
        main(["train", "--tasks", "Nope-v0", "--out", out])
    assert not (tmp_path / "never").exists()


def test_otshares_checks_raise_user_errors_that_are_value_errors():
    from otshare.config import parse_task
    from otshare.errors import UserError

    with pytest.raises(UserError) as ours:
        parse_task(":x")
    assert isinstance(ours.value, ValueError)  # the library's contract: ValueError naming it
    with pytest.raises(ValueError) as numpys:
        np.stack([np.zeros(2), np.zeros(3)])
    assert not isinstance(numpys.value, UserError)


def test_a_task_that_refuses_its_arguments_is_one_line(tmp_path, otshare):
    out = tmp_path / "run"
    proc = otshare("train", "--tasks", "MiniGrid-Empty-5x5-v0:size=2",
                   "MiniGrid-Empty-Random-5x5-v0", "--out", str(out))
    one_line(proc, "task 'MiniGrid-Empty-5x5-v0' refuses the arguments size=2 (AssertionError)")
    assert not out.exists()


def test_the_debug_flag_is_not_passed_on(tmp_path):
    saved = tmp_path / "c.json"
    assert main(["train", "--debug", "--save-config", str(saved)]) == 0  # tyro never sees it
    assert json.loads(saved.read_text())["tasks"]


def test_a_folder_of_other_settings_names_them_and_the_flags_that_continue_it(tmp_path,
                                                                              otshare):
    from otshare.agents.settings import learner_setting

    out = tmp_path / "cmp"
    out.mkdir()
    base = learner_setting("sac-stable").apply(TrainConfig(
        tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"), total_steps=2000,
        eval_every=40, eval_episodes=1, eval_greedy=True))
    (out / "compare.json").write_text(json.dumps(
        {"kind": "compare", "tasks": list(base.tasks), "groups": [], "arms": ["none"],
         "seeds": [0], "base": config_json(base), "quick": False}))
    proc = otshare("compare", *TWO, "--total-steps", "2000", "--eval-every", "40",
                   "--eval-episodes", "1", "--rules", "none", "--out", str(out))
    one_line(proc, "holds a comparison with other settings (eval_greedy)")
    assert "to continue it, add --eval-greedy" in proc.stderr


def test_report_refuses_a_folder_in_use(tmp_path, otshare):
    """`otshare report` rewrites compare.json's numbers: not while a compare trains into it."""
    from otshare.experiments.comparison import folder_lock

    out = tmp_path / "cmp"
    out.mkdir()
    (out / "compare.json").write_text(json.dumps(
        {"kind": "compare", "tasks": ["A-v0", "B-v0"], "arms": ["none"], "seeds": [0]}))
    with folder_lock(out):
        proc = otshare("report", str(out))
    one_line(proc, f"{out} is in use")
    assert not (out / "compare.md").exists()
    assert otshare("report", str(out)).returncode == 0 and (out / "compare.md").is_file()
