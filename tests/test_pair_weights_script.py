"""scripts/pair_weights.py: a comparison's share weights per unordered pair of tasks, ranked."""

import doctest
import importlib.util
import json
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("pair_weights", ROOT / "scripts" / "pair_weights.py")
pair_weights = importlib.util.module_from_spec(spec)
spec.loader.exec_module(pair_weights)


def test_its_docstring_examples_hold():
    assert doctest.testmod(pair_weights).failed == 0


def test_a_pair_is_the_mean_of_its_directions_over_seeds_and_a_missing_direction_is_left_out():
    # seed 0: a<-b 0.2, b<-a 0.6 -> 0.4; seed 1: a<-b 0.8, b<-a never drawn -> 0.8
    # a+c: seed 0 (0.1, 0.3) -> 0.2, seed 1 (0.5, 0.1) -> 0.3; b+c: 0.9 both seeds
    per_seed = [[[None, 0.2, 0.1], [0.6, None, 0.9], [0.3, 0.9, None]],
                [[None, 0.8, 0.5], [None, None, 0.9], [0.1, 0.9, None]]]
    rows = {r["pair"]: r for r in pair_weights.pair_table(["a", "b", "c"], per_seed)}
    assert math.isclose(rows["a + b"]["mean"], 0.6)
    assert math.isclose(rows["a + b"]["low"], 0.4) and math.isclose(rows["a + b"]["high"], 0.8)
    assert math.isclose(rows["a + b"]["first_from_second"], 0.5)  # a <- b: (0.2 + 0.8) / 2
    assert math.isclose(rows["a + b"]["second_from_first"], 0.6)  # b <- a: seed 0 only
    assert math.isclose(rows["a + c"]["mean"], 0.25)
    assert [rows[p]["rank"] for p in ("b + c", "a + b", "a + c")] == [1, 2, 3]


def _folder(tmp_path, weights):
    (tmp_path / "compare.json").write_text(json.dumps({
        "tasks": ["MiniGrid-LavaGapS7-v0", "MiniGrid-DistShift1-v0", "MiniGrid-MemoryS11-v0"],
        "results": {"weights": weights}}))
    return tmp_path


def test_it_prints_the_ranked_table_with_short_task_names(tmp_path, capsys):
    m = [[None, 0.7, 0.2], [0.5, None, 0.3], [0.2, 0.2, None]]  # ranks: 0.6, 0.25, 0.2
    folder = _folder(tmp_path, {"ot": {"matrix": m, "per_seed": [m]}})
    assert pair_weights.main([str(folder)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[3].startswith("| 1 | LavaGapS7 + DistShift1 | 0.600 | 0.600-0.600 | 0.700 | 0.500")
    assert lines[-2].startswith("| 2 | DistShift1 + MemoryS11 | 0.250")
    assert lines[-1].startswith("| 3 | LavaGapS7 + MemoryS11 | 0.200")


def test_a_rule_without_weights_or_a_folder_without_a_report_is_refused(tmp_path, capsys):
    folder = _folder(tmp_path, {"cds": {"matrix": [], "per_seed": []}})
    assert pair_weights.main([str(folder)]) == 2
    assert "no weight matrix for 'ot'" in capsys.readouterr().err
    assert pair_weights.main([str(tmp_path / "nothing")]) == 2
    assert "cannot be read" in capsys.readouterr().err
