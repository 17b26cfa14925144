"""benchmarks/peer.py's own arithmetic and cache, without Stable-Baselines3 (an optional extra)."""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def peer():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location("peer_benchmark", ROOT / "benchmarks" / "peer.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_final_is_the_last_fifth_and_auc_every_evaluation(peer):
    curves = [[0.0] * 8 + [0.5, 1.0], [0.0] * 8 + [1.0, 1.0]]
    got = peer.summary(curves)
    assert got["final_per_seed"] == [0.75, 1.0]  # 2 of 10 evaluations
    assert got["auc_per_seed"] == pytest.approx([0.15, 0.2])
    assert got["final"]["low"] is None  # 2 seeds: no interval (MIN_SEEDS)


def test_a_seed_is_unstable_when_it_falls_more_than_0_3_after_reaching_0_9(peer):
    curves = [[0.0, 0.95, 0.6, 0.9], [0.0, 0.95, 0.7, 0.95], [0.5, 0.8, 0.0, 0.0]]
    got = peer.summary(curves)
    assert got["falls"] == pytest.approx([0.35, 0.25, 0.0])
    assert got["unstable_seeds"] == 1


def test_a_cached_run_is_read_not_trained_and_a_changed_setting_is_another_run(peer, tmp_path,
                                                                                monkeypatch):
    from otshare.agents import settings

    args = ("ours:dqn", "MiniGrid-LavaGapS7-v0", 0, 1000, 100, 2, True)
    key = peer.cache_key(*args)
    (tmp_path / key).write_text(json.dumps({"curve": [0.1, 0.2], "wall_s": 3.0}))
    monkeypatch.setattr(peer, "run_ours", lambda *a: pytest.fail("trained a cached run"))
    assert peer.run_cached(tmp_path, *args) == ([0.1, 0.2], 3.0)
    changed = settings.LearnerSetting("dqn", settings.DQNConfig(n_step=5))
    monkeypatch.setitem(settings.LEARNER_SETTINGS, "dqn", changed)
    assert peer.cache_key(*args) != key
    assert peer.cache_key("sb3-ppo", *args[1:]) != peer.cache_key("sb3-dqn", *args[1:])


def test_the_memoryless_ceiling_is_the_better_fixed_side_played_in_the_environment(peer):
    from otshare.envs import make_env
    from otshare.seeds import eval_seed

    env = make_env("MiniGrid-MemoryS7-v0")
    sides = {}
    for turn in (0, 1):  # turn left: the upper object; turn right: the lower one
        total = 0.0
        for e in range(6):
            env.reset(seed=eval_seed(3, 0, e))
            u, r, done = env.unwrapped, 0.0, False
            while u.agent_pos[0] < u.success_pos[0] and not done:  # forward to the end
                _, r, done, _, _ = env.step(2)
            if not done:
                env.step(turn)
                _, r, _, _, _ = env.step(2)
            total += r
        sides[turn] = total / 6
    assert max(sides.values()) > 0 and min(sides.values()) < max(sides.values())
    assert peer.memoryless_ceiling("MiniGrid-MemoryS7-v0", 3, 6) == pytest.approx(
        max(sides.values()))
    assert peer.memoryless_ceiling("MiniGrid-LavaGapS7-v0", 0, 2) is None
