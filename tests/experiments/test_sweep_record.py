"""A sweep record's outcomes name their runs relative to the record's folder: a comparison that
is moved or committed names no folder of the machine it ran on, and the beyond experiment's
suites each get their own runs from the sweep record."""

import json
import os
from pathlib import Path

from otshare.experiments.sweep import rebase_outcomes, run_recorded


def _row(name, run_dir):
    return {"name": name, "run_dir": str(run_dir), "status": "done", "wall_time_s": 1.0,
            "log": str(Path(run_dir) / "log.txt")}


def test_rebase_makes_paths_inside_the_root_relative_and_keeps_others(tmp_path):
    root = tmp_path / "cmp"
    rows = [_row("a", root / "runs" / "a"),  # absolute, inside
            _row("b", "runs/b"),  # relative to root already
            _row("c", tmp_path / "elsewhere" / "c")]  # outside the root
    out = rebase_outcomes(rows, root)
    assert [o["run_dir"] for o in out] == ["runs/a", "runs/b", str(tmp_path / "elsewhere" / "c")]
    assert out[0]["log"] == "runs/a/log.txt" and out[0]["status"] == "done"
    # relative paths given against another base (the working directory, the sweep's folder)
    out = rebase_outcomes([_row("d", "cmp/runs/d")], root, tmp_path)
    assert out[0]["run_dir"] == "runs/d" and out[0]["log"] == "runs/d/log.txt"


def test_run_recorded_writes_the_previous_absolute_outcomes_relative(tmp_path):
    path = tmp_path / "cmp" / "compare.json"
    previous = {"outcomes": [_row("none-s0", tmp_path / "cmp" / "runs" / "none-s0")]}
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path / "..")  # the working directory must not matter for recorded paths
        written = run_recorded(path, previous, {"kind": "compare"}, [])
    finally:
        os.chdir(cwd)
    on_disk = json.loads(path.read_text())
    assert on_disk["outcomes"] == written["outcomes"]
    assert on_disk["outcomes"][0]["run_dir"] == "runs/none-s0"
    assert str(tmp_path) not in path.read_text()


def test_beyond_plans_take_each_suites_runs_from_the_sweep_record(tmp_path):
    from otshare.experiments.beyond import EXPERIMENT, PLAN, write_plans

    a, b = PLAN[0].suite, PLAN[1].suite
    outcomes = [_row("x", f"{EXPERIMENT}/{a}/runs/none-s0"),  # as the sweep record writes them
                _row("y", tmp_path / EXPERIMENT / b / "runs" / "ot-s1")]  # an older, absolute one
    dirs = write_plans(tmp_path, quick=True, outcomes=outcomes)
    mine = {d.name: json.loads((d / "compare.json").read_text())["outcomes"] for d in dirs}
    assert [o["run_dir"] for o in mine[a]] == ["runs/none-s0"]
    assert [o["run_dir"] for o in mine[b]] == ["runs/ot-s1"]
    assert all(not mine[e.suite] for e in PLAN[2:])
