"""Checkpoints without pickle: values restored into templates, environments restored by replay (and
the fallback when a task does not repeat itself), and pickled folders of an earlier otshare read
only when allowed."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path
from typing import NamedTuple

import gymnasium as gym
import jax
import numpy as np
import pytest
from _scripted_env import ScriptedEnv

from otshare.agents.config import PPOConfig, SACConfig
from otshare.config import TrainConfig, parse_task, save_config
from otshare.envs import make_env
from otshare.errors import UserError
from otshare.train import checkpoint, resume, train
from otshare.train.policy import load_learner_state
from otshare.train.replaylog import ReplayLog, replay_log
from otshare.train.run_dir import PICKLED_VERSION, DamagedFile, RunPaths, read_rows
from otshare.train.tasks import agent_position, make_task_env

ROOMS = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
WARNING = "could not be restored"
"""Words of the one warning line of a resume whose envs do not replay."""


def _steps(env, actions):
    return [env.step(int(a)) for a in actions]


def _as_step(reset: tuple) -> tuple:
    obs, info = reset
    return obs, 0.0, False, False, info


def _play(env, actions) -> list:
    """``env`` stepped through ``actions``, reset (unseeded) after each episode end: every
    result, a reset's as a step's (:func:`_as_step`)."""
    out = []
    for a in actions:
        out.append(env.step(int(a)))
        if out[-1][2] or out[-1][3]:
            out.append(_as_step(env.reset()))
    return out


def _same(a, b) -> None:
    """Two lists of ``step`` results are equal, arrays and infos included."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:4] == y[1:4] and x[4].keys() == y[4].keys()
        for k in x[4]:
            np.testing.assert_array_equal(x[4][k], y[4][k])


# --------------------------------------------------------------------------- the replay log
@pytest.mark.parametrize("task", ["OTShare/Room-Left-v0", "MiniGrid-Empty-5x5-v0"])
def test_the_replay_log_changes_nothing_the_env_returns(task):
    spec = parse_task(task)
    logged, plain = make_task_env(spec), make_env(spec.env_id)
    assert isinstance(logged, ReplayLog) and replay_log(logged) is logged
    assert logged.observation_space == plain.observation_space
    assert logged.action_space == plain.action_space
    assert type(logged.unwrapped) is type(plain.unwrapped) and logged.spec == plain.spec
    actions = np.random.default_rng(0).integers(0, plain.action_space.n, 300)
    for env in (logged, plain):
        env.action_space.seed(3)
    got, want = ([_as_step(env.reset(seed=5))] + _play(env, actions) for env in (logged, plain))
    _same(got, want)
    assert logged.action_space.sample() == plain.action_space.sample()
    assert list(logged.actions) == list(actions) and logged.resets[0] == (0, 5)


# --------------------------------------------------------------------------- values
class Memory(NamedTuple):
    cos: np.ndarray
    rounds: np.ndarray


@dataclasses.dataclass
class Toy:
    """A run state's kinds of field."""

    step: int
    elapsed: float
    memory: Memory
    nothing: None
    counts: np.ndarray | None
    rows: list
    rng: np.random.Generator
    key: jax.Array


def _toy(seed: int, n: int = 3) -> Toy:
    rng = np.random.default_rng(seed)
    return Toy(seed, seed / 7, Memory(rng.random((n, n)), np.asarray(seed)), None,
               None if seed == 0 else rng.integers(0, 9, (n, 5)),
               [] if seed == 0 else [{"task": "a", "agent_step": seed, "w": np.float32(0.1),
                                      "nan": float("nan"), "z": 1.5}],
               rng, jax.random.PRNGKey(seed))


def test_every_kind_of_field_is_restored_into_a_fresh_value(tmp_path):
    saved = _toy(9)
    saved.rng.random(5)  # a state that is not the seed's
    want_draws = np.random.default_rng(9)
    want_draws.bit_generator.state = saved.rng.bit_generator.state
    path = tmp_path / "state.msgpack"
    checkpoint.save_state(path, saved)
    raw = checkpoint.read_state(path, "retry")
    state = raw["rng"]["state"]  # PCG64's 128-bit integers, as decimal strings
    assert isinstance(state["state"], str) and int(state["state"]) > 2**64
    got = checkpoint.restore_fields(_toy(0), raw, str(path))
    assert got["step"] == 9 and got["elapsed"] == 9 / 7 and got["nothing"] is None
    assert type(got["memory"]) is Memory
    np.testing.assert_array_equal(got["memory"].cos, saved.memory.cos)
    np.testing.assert_array_equal(got["counts"], saved.counts)  # a None template: as saved
    got["counts"][0, 0] += 1  # writable, not a view of the file's bytes
    row = got["rows"][0]
    assert list(row) == ["task", "agent_step", "w", "nan", "z"]  # the CSV columns' order
    assert type(row["w"]) is np.float32 and row["w"] == np.float32(0.1) and np.isnan(row["nan"])
    assert isinstance(got["key"], jax.Array)
    np.testing.assert_array_equal(got["key"], saved.key)
    assert got["rng"].random() == want_draws.random()


def test_a_field_that_does_not_fit_the_fresh_state_is_refused(tmp_path):
    path = tmp_path / "state.msgpack"
    checkpoint.save_state(path, _toy(2, n=3))
    raw = checkpoint.read_state(path, "retry")
    with pytest.raises(UserError, match=r"memory.cos holds float64\[3, 3\] where this run's "
                                        r"config makes float64\[4, 4\]"):
        checkpoint.restore_fields(_toy(2, n=4), raw, str(path))
    del raw["elapsed"]
    with pytest.raises(UserError, match="another otshare version .*elapsed"):
        checkpoint.restore_fields(_toy(2), raw, str(path))


def test_a_damaged_or_foreign_file_says_what_to_do(tmp_path):
    path = tmp_path / "state.msgpack"
    checkpoint.save_state(path, _toy(2))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DamagedFile, match=f"{path} is damaged .*; delete it"):
        checkpoint.read_state(path, "delete it")
    path.write_bytes(pickle.dumps({"version": 3}))
    with pytest.raises(DamagedFile, match="is damaged"):
        checkpoint.read_state(path, "delete it")
    checkpoint.save_tree(path, {"w": np.zeros(2)})  # a learner's file, not a run state
    with pytest.raises(DamagedFile, match="holds no run state"):
        checkpoint.read_state(path, "delete it")


# --------------------------------------------------------------------------- environments
def _played(env, seed, actions, episodes_before: int):
    """``env`` reset with ``seed``, played until ``episodes_before`` episodes ended (unseeded
    resets after each), then the ``actions`` left of ``actions``: its last observation and
    position."""
    o, info = env.reset(seed=seed)
    ended = 0
    for a in actions:
        o, _, term, trunc, info = env.step(int(a))
        if term or trunc:
            o, info = env.reset()
            ended += 1
            if ended == episodes_before:
                break
    return o, info


def _mid_episode(env, actions) -> None:
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        assert not (term or trunc)


@pytest.mark.parametrize("make", [
    lambda: make_task_env(parse_task("OTShare/Room-Left-v0")),
    lambda: ReplayLog(gym.wrappers.TimeLimit(ScriptedEnv(marker=1), 50)),  # state across episodes
], ids=["minigrid-room", "scripted"])
def test_an_env_replayed_into_a_fresh_one_goes_on_as_the_original(make):
    rng = np.random.default_rng(1)
    env = make()
    _played(env, 4, rng.integers(0, 3, 10_000), episodes_before=3)
    _mid_episode(env, [0])
    obs, _, _, _, info = env.step(2)  # the saved observation, two steps into an episode
    env.action_space.sample()  # the action space's random state is restored too
    record = checkpoint.env_record(env)
    assert len(record["reset_seed"]) == 4 and record["reset_seed"] == ["4", None, None, None]
    replayed = checkpoint.replay_envs([record], lambda k: make(), np.asarray([obs]),
                                      np.asarray([agent_position(info)]))
    assert replayed is not None
    copy = replayed[0]
    assert copy.unwrapped.np_random.bit_generator.state == \
        env.unwrapped.np_random.bit_generator.state
    assert copy.action_space.sample() == env.action_space.sample()
    more = rng.integers(0, 3, 200)  # on, through episode ends and unseeded resets
    _same(_play(copy, more), _play(env, more))
    assert checkpoint.env_record(copy)["reset_at"].tolist() == \
        checkpoint.env_record(env)["reset_at"].tolist()


class Unrepeatable(gym.Env):
    """A task that does not repeat its episodes from their seeds and actions: its observations
    count every reset of every instance."""

    resets = 0

    def __init__(self, marker: int = 0):
        self.marker = marker
        self.observation_space = gym.spaces.Box(-1e6, 1e6, (3,), np.float32)
        self.action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        Unrepeatable.resets += 1
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        return np.array([Unrepeatable.resets, self.t, self.marker], np.float32)

    def step(self, action):
        self.t += 1
        return self._obs(), 0.1 * int(action), False, self.t >= 7, {}


UNREPEATABLE = "OTShareTest/Unrepeatable-v0"
if UNREPEATABLE not in gym.registry:
    gym.register(id=UNREPEATABLE, entry_point=Unrepeatable)


def test_an_env_that_does_not_repeat_itself_is_not_replayed():
    env = make_task_env(parse_task(UNREPEATABLE))
    o, _ = _played(env, 0, [1] * 10, episodes_before=1)
    _mid_episode(env, [2])
    o = env.step(0)[0]
    record = checkpoint.env_record(env)
    assert checkpoint.replay_envs([record], lambda k: make_task_env(parse_task(UNREPEATABLE)),
                                  np.asarray([o]), np.full((1, 2), np.nan)) is None
    assert checkpoint.replay_envs([None], lambda k: env, np.asarray([o]),
                                  np.full((1, 2), np.nan)) is None


# --------------------------------------------------------------------------- runs
def _room_config(**change) -> TrainConfig:
    return TrainConfig(tasks=ROOMS, sharing="full", seed=3, total_steps=2 * 240, eval_every=60,
                       eval_episodes=1, sac=SACConfig(buffer_size=200, batch_size=8,
                                                      learning_starts=30),
                       **{"engine": "python", **change})  # the host path's envs are replayed


class Killed(Exception):
    pass


def _killed_at(config, out: Path, step: int, check=lambda state: None) -> None:
    def kill(state, rows):
        if state.agent_step == step:
            check(state)
            raise Killed

    with pytest.raises(Killed):
        train(config, out, progress=False, on_eval=kill)


def _no_timing(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("env_steps_per_s", "wall_time_s")}
            for r in rows]


@pytest.mark.slow
def test_a_room_run_killed_mid_episode_resumes_by_replay_to_the_uninterrupted_rows(
        tmp_path, capsys, monkeypatch):
    config = _room_config()
    train(config, tmp_path / "whole", progress=False)
    mid = []

    def mid_episode(state):  # the envs are inside an episode when the checkpoint is written
        mid.extend(len(replay_log(e).actions) - replay_log(e).resets[-1][0] for e in state.envs)

    _killed_at(config, tmp_path / "killed", 120, mid_episode)
    assert min(mid) > 0, mid
    replayed = []
    real = checkpoint.replay_envs

    def spy(*args, **kwargs):
        replayed.append(real(*args, **kwargs))
        return replayed[-1]

    monkeypatch.setattr(checkpoint, "replay_envs", spy)
    capsys.readouterr()
    resume(tmp_path / "killed", progress=False)
    assert WARNING not in capsys.readouterr().err
    assert len(replayed) == 1 and replayed[0] is not None  # replayed, not made anew
    for name in ("metrics.csv", "sharing.csv"):
        assert _no_timing(read_rows(tmp_path / "killed" / name)) == \
            _no_timing(read_rows(tmp_path / "whole" / name)), name


@pytest.mark.slow
def test_a_task_that_does_not_repeat_itself_resumes_on_new_episodes_with_a_warning(tmp_path,
                                                                                   capsys):
    config = TrainConfig(tasks=(UNREPEATABLE, f"{UNREPEATABLE}:marker=1"), sharing="none", seed=1,
                         total_steps=2 * 80, eval_every=40, eval_episodes=1,
                         sac=SACConfig(buffer_size=100, batch_size=8, learning_starts=10))
    _killed_at(config, tmp_path / "run", 40)
    capsys.readouterr()
    resume(tmp_path / "run", progress=False)
    err = [line for line in capsys.readouterr().err.splitlines() if WARNING in line]
    assert len(err) == 1 and "otshare.seeds.restart_seed" in err[0], err
    assert [int(r["agent_step"]) for r in read_rows(tmp_path / "run" / "metrics.csv")] == \
        [40, 40, 80, 80]


# --------------------------------------------------------------------------- pickled folders
def _evil(path: Path, marker: Path) -> None:
    """A pickle that, loaded, creates ``marker``: the code a pickle can run."""

    class Touch:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    path.write_bytes(pickle.dumps(Touch()))


def _pickled_folder(root: Path, config: TrainConfig, marker: Path) -> RunPaths:
    paths = RunPaths(root)
    root.mkdir()
    save_config(config, paths.config)
    _evil(paths.pickled_checkpoint, marker)
    _evil(paths.pickled_learner_state(0), marker)
    return paths


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_a_pickled_folder_is_refused_without_allow_pickle_and_runs_nothing(tmp_path, algo):
    marker = tmp_path / "ran"
    config = TrainConfig(tasks=ROOMS, algo=algo, sharing="none", total_steps=64, eval_every=32,
                         ppo=PPOConfig(num_steps=32), sac=SACConfig(learning_starts=8),
                         engine="python")  # pickled folders are the host path's
    paths = _pickled_folder(tmp_path / "run", config, marker)
    assert paths.started()
    pickled = paths.pickled_checkpoint if algo == "sac" else paths.pickled_learner_state(0)
    words = (f"{pickled} is a pickle.*loading a pickle runs whatever code it holds.*"
             "if this folder is trusted, --allow-pickle reads it")
    with pytest.raises(UserError, match=words):
        load_learner_state(paths.root, 0)
    if algo == "sac":  # a rollout learner's resume reads no learner file
        with pytest.raises(UserError, match=words):
            resume(paths.root, progress=False)
    assert not marker.exists()
    with pytest.raises((UserError, TypeError)):  # allowed, it runs: what the refusal prevents
        load_learner_state(paths.root, 0, allow_pickle=True)
    assert marker.exists()


def test_the_command_line_refuses_a_pickled_folder_in_one_line_and_names_the_flag(tmp_path,
                                                                                  otshare):
    marker = tmp_path / "ran"
    paths = _pickled_folder(tmp_path / "run", TrainConfig(tasks=ROOMS, engine="python"), marker)
    for args in (("train", "--resume", paths.root), ("evaluate", paths.root)):
        proc = otshare(*args)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert "--allow-pickle" in lines[0] and "runs whatever code it holds" in lines[0]
    proc = otshare("train", "--allow-pickle", "--out", tmp_path / "new")
    assert proc.returncode == 2 and "give it with --resume" in proc.stderr
    assert not marker.exists()


def _as_pickled(paths: RunPaths, config, relabel=None) -> None:
    """The run's checkpoint rewritten as an earlier otshare pickled it (``checkpoint.pkl``,
    its environments not picklable)."""
    from otshare.train.state import load_state

    state = load_state(paths, config, relabel)
    payload = dict(vars(state), learners=jax.device_get(state.learners),
                   key=np.asarray(state.key), envs=None, version=PICKLED_VERSION)
    paths.pickled_checkpoint.write_bytes(pickle.dumps(payload))
    paths.checkpoint.unlink()


@pytest.mark.slow
def test_a_pickled_checkpoint_resumes_with_allow_pickle_and_then_writes_no_pickle(tmp_path,
                                                                                  capsys):
    config = _room_config()
    paths = RunPaths(tmp_path / "run")
    _killed_at(config, paths.root, 120)
    _as_pickled(paths, config)
    resume(paths.root, progress=False, allow_pickle=True)
    assert WARNING in capsys.readouterr().err  # its envs were not pickled: made anew
    assert paths.checkpoint.is_file()
    rows = read_rows(paths.metrics)
    assert [int(r["agent_step"]) for r in rows][::2] == [60, 120, 180, 240]
    _, state = load_learner_state(paths.root, 1)  # from the new file, no pickle
    assert isinstance(state.step, jax.Array)


@pytest.mark.slow
def test_evaluate_reads_a_pickled_rollout_learner_with_allow_pickle_as_the_new_file(tmp_path,
                                                                                    otshare):
    from otshare.train.playback import evaluate_run

    config = TrainConfig(tasks=ROOMS[:1], algo="ppo", sharing="none", total_steps=128,
                         eval_every=128,
                         eval_episodes=1, ppo=PPOConfig(num_steps=64))
    paths = RunPaths(tmp_path / "run")
    train(config, paths.root, progress=False)
    want = evaluate_run(paths.root, episodes=2, greedy=True)
    _, state = load_learner_state(paths.root, 0)
    paths.pickled_learner_state(0).write_bytes(pickle.dumps(jax.device_get(state)))
    paths.learner_state(0).unlink()
    with pytest.raises(UserError, match="--allow-pickle"):
        evaluate_run(paths.root, episodes=2, greedy=True)
    assert evaluate_run(paths.root, episodes=2, greedy=True, allow_pickle=True) == want
    proc = otshare("evaluate", paths.root, "--episodes", "2", "--greedy", "--allow-pickle",
                   "--json")
    assert proc.returncode == 0, proc.stderr
    assert f"{want[0].mean_return:.3f}"[:4] in proc.stdout or '"mean_return"' in proc.stdout


def test_a_pickle_naming_a_class_that_has_moved_says_so(tmp_path, monkeypatch):
    # an earlier otshare pickled the align rule's state as otshare.train.round.AlignMemory,
    # which no longer exists: the message says that, not that the file is damaged
    from otshare.train import round as round_
    from otshare.train.run_dir import load_pickle

    class AlignMemory:  # the class as it was, put where it was while pickling
        pass

    AlignMemory.__module__, AlignMemory.__qualname__ = round_.__name__, "AlignMemory"
    monkeypatch.setattr(round_, "AlignMemory", AlignMemory, raising=False)
    path = tmp_path / "checkpoint.pkl"
    path.write_bytes(pickle.dumps({"align_memory": AlignMemory()}))
    monkeypatch.delattr(round_, "AlignMemory")
    with pytest.raises(DamagedFile, match="holds a class this otshare no longer has"):
        load_pickle(path, "restart the run", allow_pickle=True)
