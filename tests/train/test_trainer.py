"""The multi-task trainer end to end: files, determinism, resume after SIGKILL, the CLI."""

import functools
import json
import os
import signal
import subprocess
import time

import pytest

from otshare.cli import main
from otshare.experiments.presets import get_preset
from otshare.train import resume, train


@pytest.fixture(scope="module")
def rows(read_rows):
    """A run file's rows less the timing columns, the only ones allowed to differ between runs."""
    return functools.partial(read_rows, timing=False)


# trains a run: every test that uses it is marked slow
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "tiny"
    train(get_preset("tiny"), out, progress=False)
    return out


@pytest.mark.slow
def test_run_directory_holds_config_manifest_metrics_checkpoint(tiny_run, rows):
    for name in ("config.json", "manifest.json", "metrics.csv", "sharing.csv",
                 "checkpoint.msgpack"):
        assert (tiny_run / name).is_file(), name
    manifest = json.loads((tiny_run / "manifest.json").read_text())
    assert manifest["seed"] == 0 and manifest["versions"]["jax"]
    metrics = rows(tiny_run / "metrics.csv")
    cfg = get_preset("tiny")
    n_evals = cfg.agent_steps // cfg.eval_every
    assert len(metrics) == 2 * n_evals  # one row per task per evaluation
    for col in ("task", "agent_step", "total_step", "eval_return", "eval_success", "share_weight"):
        assert col in metrics[0]
    assert [int(r["agent_step"]) for r in metrics[::2]] == [
        cfg.eval_every * (k + 1) for k in range(n_evals)
    ]
    assert all(int(r["total_step"]) == 2 * int(r["agent_step"]) for r in metrics)
    weights = [float(r["share_weight"]) for r in metrics]
    assert all(0.0 < w <= 1.0 for w in weights)  # ot rule, clipped to (0, 1]
    sharing = rows(tiny_run / "sharing.csv")
    assert {(r["task"], r["other"]) for r in sharing} == {
        ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"),
        ("OTShare/Room-Right-v0", "OTShare/Room-Left-v0"),
    }


@pytest.mark.slow
def test_same_seed_same_metrics(tiny_run, tmp_path, rows):
    again = tmp_path / "again"
    train(get_preset("tiny"), again, progress=False)
    assert rows(again / "metrics.csv") == rows(tiny_run / "metrics.csv")
    assert rows(again / "sharing.csv") == rows(tiny_run / "sharing.csv")


@pytest.mark.slow
def test_refuses_to_overwrite_a_run(tiny_run, tmp_path):
    with pytest.raises(FileExistsError, match="already holds a finished run; choose another --out"):
        train(get_preset("tiny"), tiny_run, progress=False)
    # an unfinished run: the message says how to continue it
    import shutil

    part = tmp_path / "part"
    shutil.copytree(tiny_run, part)
    (part / "done.json").unlink()  # the run's end not reached
    lines = (part / "metrics.csv").read_text().splitlines()
    (part / "metrics.csv").write_text("\n".join(lines[:3]) + "\n")
    with pytest.raises(FileExistsError, match=f"unfinished run; continue it with otshare train "
                                              f"--resume {part}"):
        train(get_preset("tiny"), part, progress=False)


@pytest.mark.slow
def test_resume_after_sigkill_gives_the_uninterrupted_metrics(tiny_run, tmp_path, otshare, rows):
    out = tmp_path / "killed"
    proc = otshare.popen("train", "--preset", "tiny", "--out", str(out), "--quiet",
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # Kill once at least one evaluation has been written, mid-run.
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if (out / "metrics.csv").exists() and len(rows(out / "metrics.csv")) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    written = rows(out / "metrics.csv")
    resume(out, progress=False)
    final = rows(out / "metrics.csv")
    assert final[: len(written)] == written  # nothing already written is lost or changed
    assert final == rows(tiny_run / "metrics.csv")  # and the run ends as if never killed
    assert rows(out / "sharing.csv") == rows(tiny_run / "sharing.csv")


@pytest.mark.slow
@pytest.mark.parametrize("sharing", ["none", "full", "ot"])
def test_cli_end_to_end_for_each_rule(sharing, tmp_path, capsys, rows):
    out = tmp_path / sharing
    code = main(["train", "--preset", "tiny", "--sharing", sharing, "--total-steps", "300",
                 "--out", str(out), "--quiet"])
    assert code == 0
    metrics = rows(out / "metrics.csv")
    assert len(metrics) == 2
    weights = {r["share_weight"] for r in metrics}
    if sharing == "none":
        assert weights == {"0.0"}  # the none rule weighs shared batches 0 (and skips them)
    elif sharing == "full":
        assert weights == {"1.0"}
    saved = json.loads((out / "config.json").read_text())
    assert saved["sharing"] == sharing and saved["total_steps"] == 300


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tasks", "OTShare/Nope-v0"], "unknown task id"),
        (["--total-steps", "-5"], "total_steps must be"),
        (["--sharing", "half"], "sharing"),
        (["--tasks", "OTShare/Room-Left-v0", "MiniGrid-Empty-5x5-v0"], "different action spaces"),
        (["--tasks", "OTShare/MultiColorRoom-v0:n_goals=9"], "n_goals"),
        (["--preset", "nope"], "unknown preset"),
        (["--tasks", "OTShare/Room-Left-v0:oops"], "key=value"),
    ],
)
def test_bad_configs_are_rejected_with_a_clear_message(args, message, tmp_path, otshare):
    out = otshare("train", "--preset", "tiny", *args, "--out", str(tmp_path / "r"), "--quiet",
                  timeout=300)
    assert out.returncode != 0
    assert message in out.stderr + out.stdout
    assert "Traceback" not in out.stderr


def test_resume_rejects_a_directory_that_is_not_a_run(tmp_path):
    assert main(["train", "--resume", str(tmp_path)]) == 2


@pytest.mark.slow
def test_save_and_reload_a_config_file(tmp_path):
    path = tmp_path / "cfg.json"
    assert main(["train", "--preset", "tiny", "--seed", "7", "--save-config", str(path)]) == 0
    assert json.loads(path.read_text())["seed"] == 7
    out = tmp_path / "from_file"
    assert main(["train", "--config-file", str(path), "--total-steps", "300", "--out", str(out),
                 "--quiet"]) == 0
    saved = json.loads((out / "config.json").read_text())
    assert saved["seed"] == 7 and saved["total_steps"] == 300


@pytest.mark.slow
def test_stock_minigrid_ids_with_dict_observations_train(tmp_path, rows):
    out = tmp_path / "stock"
    code = main(["train", "--preset", "tiny", "--tasks", "MiniGrid-Empty-5x5-v0",
                 "MiniGrid-Empty-Random-5x5-v0", "--total-steps", "300", "--out", str(out),
                 "--quiet"])
    assert code == 0
    metrics = rows(out / "metrics.csv")
    assert [r["task"] for r in metrics] == ["MiniGrid-Empty-5x5-v0", "MiniGrid-Empty-Random-5x5-v0"]


@pytest.mark.slow
def test_tasks_with_keyword_arguments_and_position_features(tmp_path, rows):
    out = tmp_path / "mc"
    code = main(["train", "--preset", "tiny", "--tasks",
                 "OTShare/MultiColorRoom-v0:n_goals=3,target_color=red",
                 "OTShare/MultiColorRoom-v0:n_goals=3,target_color=blue",
                 "--ot.features", "position", "--total-steps", "300", "--out", str(out), "--quiet"])
    assert code == 0
    tasks = {r["task"] for r in rows(out / "metrics.csv")}
    assert tasks == {"OTShare/MultiColorRoom-v0:n_goals=3,target_color=red",
                     "OTShare/MultiColorRoom-v0:n_goals=3,target_color=blue"}
    assert all(float(r["d_self"]) >= 0 for r in rows(out / "metrics.csv"))


@pytest.mark.slow
@pytest.mark.parametrize("overlap", [True, False])
def test_rule_overlapped_with_the_self_update_gives_the_same_run(overlap, tiny_run, tmp_path,
                                                                  monkeypatch, rows):
    # the round either dispatches the self update before the host computes the distances and
    # makes the share updates in a second call, or makes one fused call: same run either way
    from otshare.train import replay

    monkeypatch.setattr(replay, "overlap_rule", lambda: overlap)
    out = tmp_path / "run"
    train(get_preset("tiny"), out, progress=False)
    assert rows(out / "metrics.csv") == rows(tiny_run / "metrics.csv")
    assert rows(out / "sharing.csv") == rows(tiny_run / "sharing.csv")


@pytest.mark.slow
def test_rows_before_and_after_learning_starts_have_the_same_columns(tmp_path, read_rows):
    # evaluations before the first update have no SAC metrics yet: the columns must not shift
    import dataclasses

    from otshare.agents import sac

    cfg = get_preset("tiny")
    cfg = dataclasses.replace(cfg, total_steps=400, eval_every=20,
                              sac=dataclasses.replace(cfg.sac, learning_starts=100))
    train(cfg, tmp_path / "run", progress=False)
    table = read_rows(tmp_path / "run" / "metrics.csv")
    header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert set(sac.METRIC_NAMES) <= set(header)
    assert all(None not in r and len(r) == len(header) for r in table)
    walls = [float(r["wall_time_s"]) for r in table[::2]]
    assert walls == sorted(walls) and walls[-1] > 0.05
    early = [r for r in table if int(r["agent_step"]) < 100]
    late = [r for r in table if int(r["agent_step"]) > 100]
    assert early and all(r["qf_loss"] == "nan" for r in early)
    assert late and all(float(r["qf_loss"]) >= 0 for r in late)
