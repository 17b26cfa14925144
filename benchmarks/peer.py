"""Our learners beside Stable-Baselines3 (PPO and DQN) on the same tasks, budget and evaluation.

Run from the repository root (SB3 is an optional extra: ``pip install -e '.[peer]'``)::

    .venv/bin/python benchmarks/peer.py                 # MT3, 5 seeds, 200k steps per task
    .venv/bin/python benchmarks/peer.py --quick         # 1 seed, 20k steps: a smoke run
    .venv/bin/python benchmarks/peer.py --tasks MiniGrid-DoorKey-5x5-v0 --learners ours:dqn \
        sb3-ppo sb3-dqn --out benchmarks/results/peer_heldout.json   # tasks not tuned on

It prints one table and writes ``benchmarks/results/peer.json`` (``--out``) and the table as
Markdown beside it (``peer.md``). Every finished (learner, task,
seed) run is kept in ``--cache`` (default ``benchmarks/results/peer_runs/``, one JSON each, keyed
by learner, task, seed, steps, evaluation and the learner's settings): a killed benchmark loses
only the run in progress, and learners can be run in separate processes (``--learners sb3-ppo
sb3-dqn`` in one, ``--learners ours:...`` in another) and then assembled by one call with every
learner, which trains nothing that is cached.

Every (learner, task, seed) trains that task alone for ``--steps`` environment steps and is
evaluated every ``--eval-every`` steps on ``--episodes`` episodes of fresh environments reset with
otshare's evaluation seeds (:func:`otshare.seeds.eval_seed`, task index 0), with the **greedy**
action for every learner (``--sampled``: sampled actions, SB3's ``deterministic=False``). Both
sides see the same observation: the 7x7x3 MiniGrid image that :func:`otshare.envs.make_env`
gives, divided by each channel's largest index (otshare's own preprocessing) and flattened for
SB3, whose MLP is 64x64 as ours.

Learners: ``ours:SETTING`` (an otshare learner setting, e.g. ``ours:dqn``, ``ours:thesis``,
trained by ``otshare.train.train`` with ``--sharing none``; ``ours:SETTING+FIELD=VALUE...``
changes fields of the setting's hyper-parameters, e.g. ``ours:minigrid-dqn+count_bonus=0.01``); ``sb3-ppo`` (8 environments,
256-step rollouts, SB3's other defaults); ``sb3-dqn`` (replay 100k, train every 4 steps, epsilon
over 30% of the run, SB3's other defaults), the settings of issue 17's measurement;
``zoo-ppo``: rl-baselines3-zoo's published MiniGrid PPO (:data:`ZOO_PPO`, from the release
:data:`ZOO_VERSION`), with its own observation (``FlatObsWrapper``: the image and the mission
string, not otshare's scaled image) and its ``VecNormalize``, evaluated on the same episodes
with its frozen observation statistics; ``zoo-ppo-own``: the same runs evaluated as rl-zoo
evaluates MiniGrid tasks, with sampled actions (its published scores are of that), whatever
``--sampled`` says. The best of the SB3 rows (``PEERS``) on a task is the reference of the
targets.

Reported per (learner, task): the final return (mean of the last 20% of evaluations) and the
AUC (mean over every evaluation), each the mean over seeds with a 95% bootstrap CI
(``otshare.experiments.aggregate.bootstrap_ci``), the wall time per run, and the seeds whose
curve falls by more than 0.3 after first reaching 0.9 (:func:`fall_after`). The JSON records the
targets of issue 17: per task, the best of ours against the better SB3 learner (the CI of the
final-return difference above -0.02), the stability of ours, and the moonshot thresholds (on a
MiniGrid Memory task: within 0.02 of its memoryless ceiling, :func:`memoryless_ceiling`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_update import result_header, write_result  # noqa: E402

TASKS = ("MiniGrid-LavaGapS7-v0", "MiniGrid-RedBlueDoors-6x6-v0", "MiniGrid-MemoryS11-v0")
LEARNERS = ("ours:dqn", "sb3-ppo", "sb3-dqn", "zoo-ppo")
ZOO_LEARNERS = ("zoo-ppo", "zoo-ppo-own")
"""rl-zoo's PPO evaluated as every learner here, and as rl-zoo evaluates MiniGrid (sampled)."""
PEERS = ("sb3-ppo", "sb3-dqn", *ZOO_LEARNERS)
"""The Stable-Baselines3 learners; the best of them on a task is the reference of a target."""
MOONSHOT = {"MiniGrid-LavaGapS7-v0": 0.8, "MiniGrid-RedBlueDoors-6x6-v0": 0.5}
FINAL_FRAC = 0.2
STABLE_LEVEL, STABLE_FALL = 0.9, 0.3


def _flat_env(task: str):
    """The task as SB3 sees it: otshare's image observation, scaled and flattened (float32)."""
    import gymnasium as gym

    from otshare.agents.networks import MINIGRID_CHANNEL_MAX
    from otshare.envs import make_env

    env = make_env(task)
    scale = np.asarray(MINIGRID_CHANNEL_MAX, np.float32)
    size = int(np.prod(env.observation_space.shape))
    space = gym.spaces.Box(0.0, 1.0, (size,), np.float32)
    return gym.wrappers.TransformObservation(
        env, lambda o: (np.asarray(o, np.float32) / scale).reshape(-1), space)


def evaluate(act, task: str, seed: int, episodes: int) -> float:
    """Mean return of ``act(obs) -> action`` over otshare's evaluation episodes of ``task``."""
    from otshare.seeds import eval_seed

    env, total = _flat_env(task), 0.0
    for e in range(episodes):
        obs, _ = env.reset(seed=eval_seed(seed, 0, e))
        done = False
        while not done:
            obs, r, term, trunc, _ = env.step(int(act(obs)))
            total += float(r)
            done = term or trunc
    env.close()
    return total / episodes


def memoryless_ceiling(task: str, seed: int, episodes: int) -> float | None:
    """The best return a policy without memory can be sure of on a MiniGrid Memory task's
    evaluation episodes of ``seed``: the better of "always the upper object" and "always the
    lower one", each on its shortest path (forward to the end of the hallway, turn, one step),
    over the same episodes the learners are evaluated on; None for any other task.

    The cue is drawn independently of the layout, so one of the two sides is right in about
    half the episodes; which side is the better one depends on the seed's episodes.
    """
    from minigrid.envs.memory import MemoryEnv

    from otshare.envs import make_env
    from otshare.seeds import eval_seed

    env = make_env(task)
    if not isinstance(env.unwrapped, MemoryEnv):
        env.close()
        return None
    upper = lower = 0.0
    for e in range(episodes):
        env.reset(seed=eval_seed(seed, 0, e))
        u = env.unwrapped
        steps = int(u.success_pos[0] - u.agent_pos[0]) + 2
        reward = 1 - 0.9 * steps / u.max_steps
        if u.success_pos[1] < u.height // 2:
            upper += reward
        else:
            lower += reward
    env.close()
    return max(upper, lower) / episodes


def setting_of(spec: str):
    """The learner setting ``spec`` names: ``NAME`` or ``NAME+FIELD=VALUE+...`` (VALUE a Python
    literal), the named setting with those hyper-parameters changed.

    >>> setting_of("minigrid-dqn+count_bonus=0.01").hp.count_bonus
    0.01
    """
    import ast
    import dataclasses

    from otshare.agents.settings import learner_setting

    name, *changes = spec.split("+")
    setting = learner_setting(name)
    fields = {f.name for f in dataclasses.fields(setting.hp)}
    values = {}
    for change in changes:
        field, sep, value = change.partition("=")
        if not sep or field not in fields:
            raise SystemExit(f"peer.py: {change!r} in {spec!r} is not FIELD=VALUE with FIELD one "
                             f"of {type(setting.hp).__name__}'s fields")
        try:
            values[field] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            raise SystemExit(f"peer.py: {value!r} in {spec!r} is not a Python literal") from None
    return dataclasses.replace(setting, hp=dataclasses.replace(setting.hp, **values))


def run_ours(setting: str, task: str, seed: int, steps: int, every: int, episodes: int,
             greedy: bool) -> list[float]:
    import dataclasses

    from otshare.config import TrainConfig
    from otshare.train import train
    from otshare.train.run_dir import read_rows

    config = dataclasses.replace(setting_of(setting).apply(TrainConfig(
        tasks=(task,), sharing="none", seed=seed, total_steps=steps, eval_every=every,
        eval_episodes=episodes)), eval_greedy=greedy)  # every learner evaluated alike
    with tempfile.TemporaryDirectory() as tmp:
        train(config, Path(tmp) / "run", progress=False)
        return [float(r["eval_return"]) for r in read_rows(Path(tmp) / "run" / "metrics.csv")]


def run_sb3(algo: str, task: str, seed: int, steps: int, every: int, episodes: int,
            greedy: bool) -> list[float]:
    import torch
    from stable_baselines3 import DQN, PPO

    torch.set_num_threads(1)  # one core per run, as a sweep worker (wall times comparable)
    from stable_baselines3.common.env_util import make_vec_env

    curve: list[float] = []

    kwargs = {"policy_kwargs": {"net_arch": [64, 64]}, "seed": seed, "verbose": 0,
              "device": "cpu"}
    if algo == "ppo":
        env = make_vec_env(lambda: _flat_env(task), n_envs=8, seed=seed)
        model = PPO("MlpPolicy", env, n_steps=256, **kwargs)
    else:
        env = _flat_env(task)
        model = DQN("MlpPolicy", env, buffer_size=100_000, train_freq=4,
                    exploration_fraction=0.3, **kwargs)
    model.learn(total_timesteps=steps, callback=every_steps(every, lambda m: curve.append(
        evaluate(lambda o: m.predict(o, deterministic=greedy)[0], task, seed, episodes))))
    return curve


def every_steps(every: int, call):
    """An SB3 callback that calls ``call(model)`` each time another ``every`` environment steps
    have passed (the evaluation points of every SB3 learner here)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Every(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next = every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += every
                call(self.model)
            return True

    return Every()


ZOO_VERSION = "rl-zoo3 2.9.2"
"""Where :data:`ZOO_PPO` comes from: ``rl_zoo3/hyperparams/ppo.yml`` of that release (PyPI)."""
ZOO_PPO = {"n_envs": 8, "n_steps": 128, "batch_size": 64, "gae_lambda": 0.95, "gamma": 0.99,
           "n_epochs": 10, "ent_coef": 0.0, "learning_rate": 2.5e-4, "clip_range": 0.2}
"""rl-baselines3-zoo's published PPO for MiniGrid (``minigrid-defaults`` in
``hyperparams/ppo.yml``, :data:`ZOO_VERSION`): 8 envs, ``MlpPolicy`` (SB3's 64x64 tanh actor and
critic), ``minigrid.wrappers.FlatObsWrapper`` (the 7x7x3 image and the one-hot mission string,
2835 inputs) and ``normalize: true`` (``VecNormalize`` of observations and rewards)."""
ZOO_TASK_STEPS = {"MiniGrid-RedBlueDoors-6x6-v0": 512, "MiniGrid-FourRooms-v0": 512}
"""Tasks whose entry in that file overrides ``n_steps`` (every other MiniGrid task named there
takes ``minigrid-defaults`` as it is; a task the file does not name gets the defaults too)."""


def zoo_settings(task: str) -> dict:
    """rl-zoo's PPO settings for ``task`` (:data:`ZOO_PPO` with the task's override).

    >>> zoo_settings("MiniGrid-RedBlueDoors-6x6-v0")["n_steps"], zoo_settings("MiniGrid-Unlock-v0")["n_steps"]
    (512, 128)
    """
    return {**ZOO_PPO, "n_steps": ZOO_TASK_STEPS.get(task, ZOO_PPO["n_steps"])}


def _zoo_env(task: str):
    """The task as rl-zoo gives it to PPO: the stock id with ``FlatObsWrapper`` (the dict
    observation, mission included), MiniGrid's own reward and horizon."""
    import gymnasium as gym
    from minigrid.wrappers import FlatObsWrapper

    return FlatObsWrapper(gym.make(task))


def evaluate_zoo(model, venv, task: str, seed: int, episodes: int, greedy: bool) -> float:
    """Mean return over otshare's evaluation episodes (the seeds of :func:`evaluate`) of rl-zoo's
    PPO: observations normalised with the training statistics, frozen (as rl-zoo's enjoy.py
    loads them with ``training=False``), rewards as the task gives them; the greedy action, or a
    sampled one (``greedy=False``: SB3's ``deterministic=False``)."""
    from otshare.seeds import eval_seed

    env, total = _zoo_env(task), 0.0
    for e in range(episodes):
        obs, _ = env.reset(seed=eval_seed(seed, 0, e))
        done = False
        while not done:
            action, _ = model.predict(venv.normalize_obs(obs[None].astype(np.float32)),
                                      deterministic=greedy)
            obs, r, term, trunc, _ = env.step(int(action[0]))
            total += float(r)
            done = term or trunc
    env.close()
    return total / episodes


def run_zoo(task: str, seed: int, steps: int, every: int, episodes: int) -> dict[str, list]:
    """rl-zoo's published MiniGrid PPO (:func:`zoo_settings`) on ``task``, evaluated every
    ``every`` steps on the same episodes as every learner here, both ways: ``{"greedy": curve,
    "sampled": curve}``. rl-zoo's own evaluation of MiniGrid tasks is the sampled one (its
    enjoy.py: ``stochastic = ... (is_atari or is_minigrid) and not args.deterministic``), and
    its published scores are of that; ours are greedy."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    hp = zoo_settings(task)
    venv = VecNormalize(make_vec_env(lambda: _zoo_env(task), n_envs=hp.pop("n_envs"), seed=seed),
                        gamma=hp["gamma"])
    curves: dict[str, list] = {"greedy": [], "sampled": []}

    def evaluate_both(model) -> None:
        for mode, curve in curves.items():
            curve.append(evaluate_zoo(model, venv, task, seed, episodes, mode == "greedy"))

    model = PPO("MlpPolicy", venv, seed=seed, verbose=0, device="cpu", **hp)
    model.learn(total_timesteps=steps, callback=every_steps(every, evaluate_both))
    return curves


def cache_key(learner: str, task: str, seed: int, steps: int, every: int, episodes: int,
              greedy: bool) -> str:
    """The file name of a run in the cache: readable fields and a hash of everything that makes
    the run (for ``ours:SETTING``, the setting's full hyper-parameters, so a changed setting is
    trained anew)."""
    detail = [learner, task, seed, steps, every, episodes, greedy]
    if learner.startswith("ours:"):
        setting = setting_of(learner.split(":", 1)[1])
        # the learner and its hyper-parameters (the evaluation is its own field of the key)
        detail.append(f"LearnerSetting(algo={setting.algo!r}, hp={setting.hp!r})")
    elif learner in ZOO_LEARNERS:  # one run gives both evaluations: one key
        detail = ["zoo-ppo", task, seed, steps, every, episodes,
                  repr(sorted(zoo_settings(task).items()))]
    digest = hashlib.sha256(repr(detail).encode()).hexdigest()[:10]
    name = "zoo-ppo" if learner in ZOO_LEARNERS else learner.replace(":", "-")
    return f"{name}_{task}_s{seed}_{steps}_{digest}.json"


def run_cached(cache: Path, learner: str, task: str, seed: int, steps: int, every: int,
               episodes: int, greedy: bool) -> tuple[list[float], float]:
    """(curve, wall seconds) of one run, from ``cache`` or trained now and then cached."""
    path = cache / cache_key(learner, task, seed, steps, every, episodes, greedy)
    if path.exists():
        record = json.loads(path.read_text())
        return _curve_of(record, learner, greedy), record["wall_s"]
    t0 = time.perf_counter()
    record = {"learner": learner, "task": task, "seed": seed, "steps": steps}
    if learner.startswith("ours:"):
        record["curve"] = run_ours(learner.split(":", 1)[1], task, seed, steps, every, episodes,
                                   greedy)
    elif learner in ("sb3-ppo", "sb3-dqn"):
        record["curve"] = run_sb3(learner[4:], task, seed, steps, every, episodes, greedy)
    elif learner in ZOO_LEARNERS:
        record.update(learner="zoo-ppo", curves=run_zoo(task, seed, steps, every, episodes))
    else:
        raise SystemExit(f"peer.py: unknown learner {learner!r}; give ours:SETTING, sb3-ppo, "
                         f"sb3-dqn or {' or '.join(ZOO_LEARNERS)}")
    record["wall_s"] = time.perf_counter() - t0
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record) + "\n")
    tmp.replace(path)
    return _curve_of(record, learner, greedy), record["wall_s"]


def _curve_of(record: dict, learner: str, greedy: bool) -> list[float]:
    """The curve of ``learner`` in a cached run: its one curve, or for rl-zoo's PPO the greedy
    or sampled one (``zoo-ppo``: as every learner, ``zoo-ppo-own``: rl-zoo's own, sampled)."""
    if "curves" not in record:
        return record["curve"]
    if learner == "zoo-ppo-own":
        return record["curves"]["sampled"]
    return record["curves"]["greedy" if greedy else "sampled"]


def _ci(per_seed: np.ndarray) -> dict:
    """Mean over seeds with its 95% bootstrap CI; no CI from fewer seeds than a comparison's
    verdict needs (``MIN_SEEDS``, docs/compare.md)."""
    from otshare.experiments import aggregate as agg
    from otshare.experiments.report.verdicts import MIN_SEEDS

    if len(per_seed) < MIN_SEEDS:
        return {"estimate": float(per_seed.mean()), "low": None, "high": None}
    return dict(agg.bootstrap_ci(per_seed[:, None], agg.mean, 2000).__dict__)


def fall_after(curve: list[float], level: float = STABLE_LEVEL) -> float:
    """How far a curve falls below its value at its first evaluation at or above ``level``
    (0 if it never gets there): issue 17's stability measure, as ``scripts/stability.py``.

    >>> round(fall_after([0.2, 0.95, 0.4, 0.97]), 2), fall_after([0.5, 0.6])
    (0.55, 0.0)
    """
    for k, v in enumerate(curve):
        if v >= level:
            return float(v - min(curve[k:]))
    return 0.0


def summary(curves: list[list[float]]) -> dict:
    """Final return (last 20% of evaluations) and AUC (every evaluation) over seeds, and the
    seeds whose curve falls by more than ``STABLE_FALL`` after first reaching ``STABLE_LEVEL``."""
    n = min(len(c) for c in curves)
    arr = np.array([c[:n] for c in curves], np.float64)
    last = max(1, int(round(FINAL_FRAC * n)))
    final, auc = arr[:, -last:].mean(1), arr.mean(1)
    falls = [fall_after(list(c)) for c in arr]
    return {"final": _ci(final), "auc": _ci(auc), "final_per_seed": final.tolist(),
            "auc_per_seed": auc.tolist(), "evaluations": n, "falls": falls,
            "unstable_seeds": sum(f > STABLE_FALL for f in falls)}


def _fmt(c: dict) -> str:
    if c["low"] is None:
        return f"{c['estimate']:.3f} [CI not computed]"
    return f"{c['estimate']:.3f} [{c['low']:.3f}, {c['high']:.3f}]"


def markdown(results: dict, header: str) -> str:
    """The table as Markdown (one row per task and learner, as the reports under docs/results
    show it), below the comment line ``header``.

    >>> r = {"final": {"estimate": 0.5, "low": 0.25, "high": 0.75}, "auc": {"estimate": 0.2,
    ...      "low": None, "high": None}, "final_per_seed": [0.25, 0.75], "wall_s": [10.0, 30.0],
    ...      "unstable_seeds": 0}
    >>> print(markdown({"MiniGrid-X-v0": {"sb3-ppo": r}}, "h").splitlines()[-1])
    | X | sb3-ppo | 0.500 [0.250, 0.750] | 0.200 [CI not computed] | 0.25, 0.75 | 20 | 0 of 2 |
    """
    lines = [f"<!-- {header} -->",
             "| task | learner | final [95% CI] | AUC [95% CI] | final per seed | s per run "
             f"| seeds falling > {STABLE_FALL} after {STABLE_LEVEL} |",
             "|---|---|---|---|---|---|---|"]
    for task, by in results.items():
        name = task.removeprefix("MiniGrid-").removesuffix("-v0")
        for learner, r in by.items():
            seeds = ", ".join(f"{x:.2f}" for x in r["final_per_seed"])
            lines.append(f"| {name} | {learner} | {_fmt(r['final'])} | {_fmt(r['auc'])} | "
                         f"{seeds} | {np.mean(r['wall_s']):.0f} | {r['unstable_seeds']} of "
                         f"{len(r['wall_s'])} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--learners", nargs="+", default=list(LEARNERS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--eval-every", type=int, default=None, help="default: steps / 20")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--sampled", action="store_true", help="sampled, not greedy, actions")
    parser.add_argument("--quick", action="store_true", help="1 seed, 20k steps")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/peer.json"))
    parser.add_argument("--cache", type=Path, default=Path("benchmarks/results/peer_runs"),
                        help="folder of finished runs (reused; see the module docstring)")
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.steps = 1, 20_000
    every = args.eval_every or max(1, args.steps // 20)
    greedy = not args.sampled
    results: dict = {}
    for task in args.tasks:
        for learner in args.learners:
            curves, walls = [], []
            for seed in range(args.seeds):
                curve, wall = run_cached(args.cache, learner, task, seed, args.steps, every,
                                         args.episodes, greedy)
                walls.append(wall)
                curves.append(curve)
                print(f"{task} {learner} seed {seed}: last evaluation {curve[-1]:.3f} "
                      f"({walls[-1]:.0f} s)", flush=True)
            results.setdefault(task, {})[learner] = {**summary(curves), "wall_s": walls}
    targets = []
    for task, by in results.items():
        ours = [k for k in by if k.startswith("ours:")]
        peers = [k for k in by if k in PEERS]
        if ours and peers:
            best = max(ours, key=lambda k: by[k]["final"]["estimate"])
            peer = max(peers, key=lambda k: by[k]["final"]["estimate"])
            diff = np.subtract(by[best]["final_per_seed"], by[peer]["final_per_seed"])
            low = _ci(diff)["low"]  # the bootstrap CI of the mean difference over seeds
            targets.append({"name": f"{task}: {best} final - {peer} final (CI low)",
                            "value": low, "target": -0.02,
                            "met": None if low is None else low > -0.02})
        for k in ours:
            targets.append({"name": f"{task}: {k} seeds falling > {STABLE_FALL} after "
                                    f"{STABLE_LEVEL}", "value": by[k]["unstable_seeds"],
                            "target": 0, "met": by[k]["unstable_seeds"] == 0})
        if task in MOONSHOT and ours:
            value = max(by[k]["final"]["estimate"] for k in ours)
            targets.append({"name": f"{task}: moonshot final return", "value": value,
                            "target": MOONSHOT[task], "met": value >= MOONSHOT[task]})
        ceiling = [memoryless_ceiling(task, s, args.episodes) for s in range(args.seeds)]
        if ours and None not in ceiling:  # the moonshot on Memory tasks: at the ceiling
            value = max(by[k]["final"]["estimate"] for k in ours)
            level = float(np.mean(ceiling))
            targets.append({"name": f"{task}: moonshot final return, at the memoryless ceiling "
                                    f"(mean over seeds {level:.3f}, per seed "
                                    f"{', '.join(f'{c:.3f}' for c in ceiling)}; within 0.02)",
                            "value": value, "target": level - 0.02,
                            "met": value >= level - 0.02})
    print(f"\n{'task':32s} {'learner':18s} {'final [95% CI]':26s} {'AUC [95% CI]':26s} s/run "
          f"falls>{STABLE_FALL}")
    for task, by in results.items():
        for learner, r in by.items():
            print(f"{task:32s} {learner:18s} {_fmt(r['final']):26s} {_fmt(r['auc']):26s} "
                  f"{np.mean(r['wall_s']):5.0f} {r['unstable_seeds']}/{len(r['wall_s'])}")
    for t in targets:
        print(f"target: {t['name']}: {t['value']} (target {t['target']}, met: {t['met']})")
    command = " ".join(["python benchmarks/peer.py", *sys.argv[1:]])
    write_result(args.out, {**result_header("peer", command, args.quick),
                            "steps": args.steps, "seeds": args.seeds, "eval_every": every,
                            "episodes": args.episodes, "greedy": greedy, "results": results,
                            "targets": targets})
    table = args.out.with_suffix(".md")
    table.write_text(markdown(results, f"{args.out.name}: steps {args.steps}, seeds "
                                       f"{args.seeds}, eval every {every}, {args.episodes} "
                                       f"episodes, greedy {greedy}"))
    print(f"wrote {table}")


if __name__ == "__main__":
    main()
