"""scripts/ot_screen.py: OT-weight candidates scored on the replay buffers of finished runs, on
hand-built buffers where the families are known."""

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np

from otshare.train import checkpoint, run_dir
from otshare.train.buffer import ReplayBuffers, Transitions

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("ot_screen", ROOT / "scripts" / "ot_screen.py")
ot_screen = importlib.util.module_from_spec(spec)
spec.loader.exec_module(ot_screen)

ROWS = 400


def _buffers(obs: np.ndarray, reward: np.ndarray, terminated: np.ndarray) -> ReplayBuffers:
    n = obs.shape[0]
    data = Transitions(obs, np.zeros((n, ROWS), np.int32), reward.astype(np.float32), obs,
                       terminated, np.zeros((n, ROWS, 2), np.float32),
                       np.zeros((n, ROWS, 0), np.float32))
    return ReplayBuffers(data, ROWS, 0)


@dataclasses.dataclass
class _Saved:
    """The one field of a run state the screen reads."""

    buffers: ReplayBuffers


def _write(root: Path, buffers: ReplayBuffers) -> Path:
    paths = run_dir.RunPaths(root)
    root.mkdir(parents=True)
    checkpoint.save_state(paths.checkpoint, _Saved(buffers))
    n = buffers.data.obs.shape[0]
    (root / "config.json").write_text(json.dumps({"tasks": [f"t{i}" for i in range(n)],
                                                  "groups": ["0+1", "2+3"]}))
    return root


def _family_obs(rng, shift):
    """(ROWS, 3, 3, 3) uint8 observations; the families differ by ``shift`` in every cell."""
    return rng.integers(0, 4, size=(ROWS, 3, 3, 3)).astype(np.uint8) + np.uint8(shift)


def test_families_that_differ_in_their_states_are_recovered_by_every_distance(tmp_path):
    rng = np.random.default_rng(0)
    obs = np.stack([_family_obs(rng, s) for s in (0, 0, 3, 3)])
    reward = (rng.random((4, ROWS)) < 0.2).astype(np.float32)
    run = _write(tmp_path / "run", _buffers(obs, reward, reward > 0))
    out = ot_screen.screen_run(run, ot_screen.group_ids(run), draws=3, slow_draws=1, seed=0)
    for name, c in out["candidates"].items():
        m = np.array(c["matrix"], dtype=float)
        within = m[[0, 1, 2, 3], [1, 0, 3, 2]]
        across = m[[0, 0, 1, 1, 2, 2, 3, 3], [2, 3, 2, 3, 0, 1, 0, 1]]
        # every within-family weight above every across-family one, by a margin
        assert within.min() > across.max() + 0.3, name
        assert c["rank_correlation"] > 0.8, name  # 0.819 is the most with 4 pairs of 12 tied


def test_same_states_with_other_rewards_are_told_apart_by_the_rewarded_rows(tmp_path):
    # every task sees the same states; family 0+1 is rewarded where the first cell is 0,
    # family 2+3 where it is 1: the rewarded rows differ, the states do not
    rng = np.random.default_rng(1)
    obs = np.stack([_family_obs(rng, 0) for _ in range(4)])
    first = obs[:, :, 0, 0, 0]
    reward = np.stack([first[t] == (0 if t < 2 else 1) for t in range(4)]).astype(np.float32)
    run = _write(tmp_path / "run", _buffers(obs, reward, reward > 0))
    out = ot_screen.screen_run(run, ot_screen.group_ids(run), draws=6, slow_draws=0, seed=0)
    c = out["candidates"]
    assert c["sliced_rewarded_rows"]["rank_correlation"] > 0.5
    m = np.array(c["sliced"]["matrix"], dtype=float)
    assert np.nanmax(m) - np.nanmin(m) < 0.15  # the state-only distance sees one distribution
    assert c["exact"]["draws"] == 0 and np.isnan(c["exact"]["rank_correlation"])


def test_the_reward_features_weigh_a_partner_with_other_rewards_down(tmp_path):
    # the same states and no episode end everywhere; every row of family 0+1 is rewarded,
    # none of 2+3's
    rng = np.random.default_rng(3)
    obs = np.stack([_family_obs(rng, 0) for _ in range(4)])
    reward = np.repeat([[1.0], [1.0], [0.0], [0.0]], ROWS, axis=1).astype(np.float32)
    run = _write(tmp_path / "run", _buffers(obs, reward, np.zeros_like(reward, bool)))
    out = ot_screen.screen_run(run, ot_screen.group_ids(run), draws=4, slow_draws=0, seed=0)
    m = np.array(out["candidates"]["sliced_reward_features"]["matrix"], dtype=float)
    assert min(m[0, 1], m[2, 3]) > max(m[0, 2], m[2, 0]) + 0.3
    plain = np.array(out["candidates"]["sliced"]["matrix"], dtype=float)
    assert np.nanmax(plain) - np.nanmin(plain) < 0.15


def test_main_writes_the_table_and_refuses_an_unfinished_run(tmp_path, capsys):
    rng = np.random.default_rng(2)
    obs = np.stack([_family_obs(rng, s) for s in (0, 0, 3, 3)])
    reward = (rng.random((4, ROWS)) < 0.2).astype(np.float32)
    run = _write(tmp_path / "run", _buffers(obs, reward, reward > 0))
    out = tmp_path / "screen.json"
    assert ot_screen.main([str(run), "--draws", "2", "--slow-draws", "1", "--out", str(out)]) == 0
    summary = json.loads(out.read_text())["summary"]
    assert summary["sliced"]["rank_correlation"] > 0.8
    assert "| sliced |" in capsys.readouterr().out
    # screened alone or combined from its JSON, a run gives the same figures
    again = tmp_path / "again.json"
    assert ot_screen.main([str(out), str(out), "--combine", "--out", str(again)]) == 0
    combined = json.loads(again.read_text())["summary"]["sliced"]
    assert combined["per_run"] == 2 * summary["sliced"]["per_run"]
    (tmp_path / "empty").mkdir()
    assert ot_screen.main([str(tmp_path / "empty"), "--out", str(out)]) == 2
    assert "no checkpoint.msgpack" in capsys.readouterr().err
