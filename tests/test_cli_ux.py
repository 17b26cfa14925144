"""What a new user meets: the main job, a run that explains itself, clear errors (issue 13)."""

import json
import os
import shutil
import signal
import struct
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TINY = ["train", "--preset", "tiny"]


def one_line_error(proc, needle):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    err = proc.stderr.strip()
    assert err.startswith("otshare: error:") and "\n" not in err and "Traceback" not in err, err
    assert needle in err, err


# trains a run: every test that uses it is marked slow
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory, otshare):
    out = tmp_path_factory.mktemp("ux") / "run"
    proc = otshare(*TINY, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out, proc


# --------------------------------------------------------------------------- a run explains itself
@pytest.mark.slow
def test_a_run_says_what_it_does_while_and_after(finished_run):
    out, proc = finished_run
    err = proc.stderr
    first = err.splitlines()[0]
    for part in ("otshare train: 2 tasks (Room-Left-v0, Room-Right-v0)", "sharing ot",
                 "seed 0", "600 steps (300 per task)", f"writing to {out}", "SAC (n-step 1"):
        assert part in first, first
    assert "step 150/300: Room-Left-v0 R " in err and "; Room-Right-v0 R " in err  # names
    assert "300/300 agent steps" in err and "ETA" in err
    assert "last evaluation" in err and "mean share weight" in err
    assert f"wrote: {out / 'config.json'}" in err and str(out / "learning_curve.png") in err
    assert (out / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"
    assert proc.stdout.strip() == f"run finished: {out}"


@pytest.mark.slow
def test_one_budget_and_no_constant_columns(finished_run):
    out, _ = finished_run
    saved = json.loads((out / "config.json").read_text())
    assert "total_timesteps" not in json.dumps(saved) and saved["total_steps"] == 600
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "weight_mean" not in header and "share_weight" in header


@pytest.mark.slow
def test_success_is_not_reported_for_a_task_without_a_goal(tmp_path, otshare, read_rows):
    out = tmp_path / "cartpole"
    proc = otshare("train", "--tasks", "CartPole-v1", "CartPole-v1:max_episode_steps=500",
                   "--total-steps", "200",
                   "--eval-every", "50", "--eval-episodes", "2", "--sac.learning-starts", "20",
                   "--sac.batch-size", "16", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    rows = read_rows(out / "metrics.csv")
    assert rows and all(r["eval_success"] == "nan" for r in rows)
    assert all(float(r["eval_return"]) > 0 for r in rows)  # the pole stood for a while


@pytest.mark.slow
def test_tensorboard_scalars(tmp_path, otshare):
    pytest.importorskip("tensorboardX")
    from tensorboardX.proto import event_pb2

    out = tmp_path / "tb"
    proc = otshare(*TINY, "--total-steps", "300", "--tensorboard", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    tags, steps = set(), set()
    for path in (out / "tensorboard").iterdir():
        data = path.read_bytes()
        pos = 0
        while pos < len(data):  # TFRecord: length, crc, record, crc
            (n,) = struct.unpack("<Q", data[pos:pos + 8])
            event = event_pb2.Event.FromString(data[pos + 12:pos + 12 + n])
            pos += 12 + n + 4
            for v in event.summary.value:
                tags.add(v.tag)
                steps.add(event.step)
    assert "OTShare/Room-Left-v0/eval_return" in tags and "OTShare/Room-Right-v0/qf_loss" in tags
    assert steps == {300}


# --------------------------------------------------------------------------- errors, and nothing half-made
def test_version(otshare):
    proc = otshare("--version")
    assert proc.returncode == 0 and proc.stdout.startswith("otshare 0.")


@pytest.mark.parametrize("content, needle", [
    ("[1, 2]", "must be a JSON object of TrainConfig fields"),
    ('"hello"', "(as written by --save-config), got a str"),
    ('{"total_steps": "abc"}', "total_steps must be an integer, got 'abc'"),
    ("{not json", "is not valid JSON"),
])
def test_bad_config_files(content, needle, tmp_path, otshare):
    cfg = tmp_path / "c.json"
    cfg.write_text(content)
    proc = otshare("train", "--config-file", str(cfg), "--out", str(tmp_path / "run"))
    one_line_error(proc, needle)
    assert str(cfg) in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.json"]


def test_out_on_a_file(tmp_path, otshare):
    f = tmp_path / "afile"
    f.write_text("x")
    one_line_error(otshare(*TINY, "--out", str(f)), "is a file; give a directory")
    assert f.read_text() == "x"


@pytest.mark.parametrize("tasks", [["OTShare/Nope-v0"],
                                   ["OTShare/Room-Left-v0", "MiniGrid-Empty-5x5-v0"]])
def test_a_refused_run_leaves_no_folder(tasks, tmp_path, otshare):
    out = tmp_path / "never"
    proc = otshare(*TINY, "--tasks", *tasks, "--out", str(out))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert not out.exists()


@pytest.mark.slow
def test_resume_a_finished_run_says_so(finished_run, otshare):
    out, _ = finished_run
    proc = otshare("train", "--resume", str(out))
    assert proc.returncode == 0
    assert f"{out} is finished already" in proc.stdout
    one_line_error(otshare(*TINY, "--out", str(out)), "already holds a finished run")


@pytest.mark.slow
def test_resume_on_a_damaged_checkpoint_or_config(finished_run, tmp_path, otshare):
    out, _ = finished_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    (run / "done.json").unlink()  # the run's end not reached
    lines = (run / "metrics.csv").read_text().splitlines()
    (run / "metrics.csv").write_text("\n".join(lines[:3]) + "\n")  # unfinished
    data = (run / "checkpoint.msgpack").read_bytes()
    (run / "checkpoint.msgpack").write_bytes(data[: len(data) // 2])
    proc = otshare("train", "--resume", str(run))
    one_line_error(proc, f"{run / 'checkpoint.msgpack'} is damaged")
    assert "metrics.csv keeps every row" in proc.stderr
    assert "delete checkpoint.msgpack" in proc.stderr
    (run / "config.json").write_text("{broken")
    one_line_error(otshare("train", "--resume", str(run)), f"{run / 'config.json'} is damaged")


@pytest.mark.slow
def test_ctrl_c_names_the_resume_command(tmp_path, otshare):
    out = tmp_path / "run"
    # a budget far past the first checkpoint: on a loaded machine the polling below may wake
    # late, and a 4000-step run had then already finished (exit 0) when the signal came
    proc = otshare.popen(*TINY, "--total-steps", "40000", "--out", str(out), "--quiet",
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while time.time() < deadline and not (out / "checkpoint.msgpack").exists():
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert f"continue with: otshare train --resume {out}" in err and "Traceback" not in err


# --------------------------------------------------------------------------- smaller
def test_show_task_takes_stock_minigrid_ids(tmp_path, otshare):
    png = tmp_path / "lava.png"
    proc = otshare("show-task", "MiniGrid-LavaGapS7-v0", "--episodes", "1", "--out", str(png))
    assert proc.returncode == 0, proc.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"
    one_line_error(otshare("show-task", "CartPole-v1"), "is not a MiniGrid task")


@pytest.mark.slow
def test_load_policy_drives_a_raw_minigrid_env(finished_run):
    import gymnasium as gym
    import minigrid  # noqa: F401

    from otshare.train import load_policy

    out, _ = finished_run
    policy = load_policy(out, 0, greedy=True)
    env = gym.make("MiniGrid-Empty-5x5-v0")
    obs, _ = env.reset(seed=0)
    assert isinstance(obs, dict)
    a = policy(obs)
    assert a in (0, 1, 2)
    env.step(a)
    with pytest.raises(ValueError, match="needs an 'image' entry"):
        policy({"direction": 0})


def test_the_command_line_starts_without_the_heavy_libraries(otshare):
    code = ("import sys, otshare.cli; from otshare.cli import main; "
            "heavy = [m for m in ('jax', 'ot', 'matplotlib', 'ray', 'flax', 'torch') "
            "if m in sys.modules]; print(heavy)")
    out = otshare.python("-c", code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_the_main_job_writes_into_the_checkout_whatever_the_current_folder(tmp_path):
    """scripts/run.sh without arguments runs the main job into runs/compare-rooms of the
    checkout the script is in, also when started from another folder (a relative --out used to
    retrain everything there). Checked on a copy of the script in a stand-in checkout whose
    otshare only prints what it was asked to do."""
    fake = tmp_path / "checkout"
    (fake / "scripts").mkdir(parents=True)
    (fake / ".venv" / "bin").mkdir(parents=True)
    shutil.copy(ROOT / "scripts" / "run.sh", fake / "scripts" / "run.sh")
    (fake / "scripts" / "ensure_env.sh").write_text("exit 0\n")
    stub = fake / ".venv" / "bin" / "otshare"
    stub.write_text('#!/usr/bin/env bash\necho "$PWD"\necho "$@"\n')
    stub.chmod(0o755)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "OTSHARE_MAIN_OUT"}
    proc = subprocess.run(["bash", str(fake / "scripts" / "run.sh")], cwd=elsewhere, env=env,
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    cwd, args = proc.stdout.splitlines()
    assert Path(cwd).resolve() == fake.resolve()
    assert args.startswith("compare --suite rooms") and args.endswith("--out runs/compare-rooms")
    proc = subprocess.run(["bash", str(fake / "scripts" / "run.sh"), "toy"], cwd=elsewhere,
                          env=env, capture_output=True, text=True, check=False)
    assert proc.stdout.splitlines() == [str(elsewhere), "toy"]  # other commands: as given


@pytest.mark.slow
def test_readme_main_command_in_a_fresh_folder(tmp_path):
    # the README's main command, as a new user runs it, from a folder of their own; its output
    # folder set to one of the test's (OTSHARE_MAIN_OUT), not the checkout's runs/compare-rooms
    root = tmp_path / "runs" / "compare-rooms"
    env = dict(os.environ, OTSHARE_MAIN_OUT=str(root))
    # in its own process group, so that a timeout stops the comparison's workers too (killing
    # only bash left them training, orphaned, for the rest of the test session)
    proc = subprocess.Popen(["bash", str(ROOT / "scripts" / "run.sh")], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=900)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("the main command took more than 900 s")
    assert proc.returncode == 0, err[-3000:]
    for rule in ("none", "none-2x", "full", "ot"):
        assert any(line.split("│")[1].strip() == rule for line in out.splitlines()
                   if line.count("│") >= 4), out
    assert "AUC (whole run)" in out and "[" in out  # CIs
    assert f"report: {root / 'compare.md'}" in " ".join(out.split())
    assert (root / "compare.md").is_file() and (root / "figures" / "learning_curves.png").is_file()
    plan = json.loads((root / "compare.json").read_text())
    assert plan["arms"] == ["none", "none-2x", "full", "ot"] and plan["seeds"] == [0, 1, 2]
    assert all(o["status"] == "done" for o in plan["outcomes"])
