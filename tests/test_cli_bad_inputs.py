"""Issue 19: inputs `otshare compare` and `otshare report` refuse before they train or write
anything: one line, exit status 2, nothing left behind; and compare's --help lists only the flags
compare takes."""

import json
import re
import subprocess
import sys

import pytest

TWO = ["--tasks", "OTShare/Room-Left-v0", "OTShare/Room-Right-v0"]
TINY = ["--total-steps", "240", "--eval-every", "40", "--eval-episodes", "1",
        "--sac.learning-starts", "20", "--sac.batch-size", "16", "--sac.buffer-size", "200"]


def otshare(*args):
    return subprocess.run([sys.executable, "-m", "otshare.cli", *args], capture_output=True,
                          text=True, timeout=300, check=False)


def _refused(proc, message):
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0


def _files(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("args, message", [
    (["--tasks", "OTShare/Room-Left-v0"], "compare needs at least 2 tasks"),
    ([*TWO, "--workers", "0"], "--workers must be at least 1, got 0"),
    ([*TWO, "--workers", "-3"], "--workers must be at least 1, got -3"),
])
def test_compare_refuses_before_writing(args, message, tmp_path):
    out = tmp_path / "cmp"
    _refused(otshare("compare", *args, *TINY, "--out", str(out)), message)
    assert not out.exists()


def test_compare_refuses_a_train_run_folder(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    (run / "metrics.csv").write_text("task\n")
    before = _files(run)
    _refused(otshare("compare", *TWO, *TINY, "--out", str(run)), "holds an otshare train run")
    assert _files(run) == before  # no compare.json, no runs/


def test_report_of_a_one_task_comparison_is_one_line(tmp_path):
    (tmp_path / "compare.json").write_text(json.dumps(
        {"kind": "compare", "tasks": ["OTShare/Room-Left-v0"], "arms": ["none"], "seeds": [0]}))
    _refused(otshare("report", str(tmp_path)), "needs at least 2 tasks")


def test_compare_help_lists_only_compares_flags():
    helped = otshare("compare", "--help")
    assert helped.returncode == 0
    flags = set(re.findall(r"^│ (--[\w.-]+)", helped.stdout, re.MULTILINE))  # the option lines
    assert {"--rules", "--share-rewards", "--seeds", "--share-with"} <= flags
    assert not {"--sharing", "--share-reward", "--seed"} & flags
    assert "at least 600 per task" in helped.stdout  # --quick's floor
