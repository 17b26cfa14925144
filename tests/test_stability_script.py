"""scripts/stability.py: the largest fall of a run's evaluation return after it first reached a
level, counted over a comparison's runs."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("stability", ROOT / "scripts" / "stability.py")
stability = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stability)


def _rows(*tasks):
    return [{"task": f"t{i}", "task_index": i, "eval_return": y}
            for i, ys in enumerate(tasks) for y in ys]


def test_the_fall_counts_only_after_the_level_and_takes_the_worst_task():
    # task 0 falls 0.55 after reaching 0.95 (the 0.2 before it does not count); task 1 never
    # reaches 0.9; task 2 falls 0.1
    rows = [{k: str(v) for k, v in r.items()} for r in
            _rows((0.2, 0.95, 0.4, 0.97), (0.5, 0.1, 0.8), (0.9, 0.8, 0.9))]
    assert abs(stability.largest_fall(rows, 0.9) - 0.55) < 1e-9
    assert abs(stability.largest_fall(rows[4:], 0.9) - 0.1) < 1e-9
    assert stability.largest_fall(rows[4:7], 0.9) == 0.0  # never reached


def test_it_counts_the_runs_of_a_comparison(tmp_path, write_run, monkeypatch, capsys):
    from otshare import checks
    from otshare.config import TrainConfig

    cfg = checks.unchecked(TrainConfig, tasks=("a", "b"), total_steps=4)
    write_run(tmp_path / "runs" / "none-s0", cfg, _rows((0.95, 0.2), (0.5, 0.6)))
    write_run(tmp_path / "runs" / "ot-s0", cfg, _rows((0.95, 0.9), (0.9, 0.95)))
    monkeypatch.setattr("sys.argv", ["stability.py", str(tmp_path)])
    assert stability.main() == 0
    out = capsys.readouterr().out
    assert "none-s0" in out and "0.750  FALLS" in out
    assert out.strip().endswith("1 of 2 runs fall by more than 0.3")
