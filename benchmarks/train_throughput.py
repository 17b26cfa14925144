"""Agent-updates and env steps per second of whole ``otshare.train.train`` runs, 2 to 12 tasks (issue 5).

Run from the repository root::

    .venv/bin/python benchmarks/train_throughput.py            # full run, about 3-5 minutes
    .venv/bin/python benchmarks/train_throughput.py --quick    # smoke run, under 1 minute
    .venv/bin/python benchmarks/train_throughput.py --profile 2 6   # section timing + cProfile

It prints a table and writes ``benchmarks/results/train_throughput.json`` (``--profile``:
``benchmarks/results/train_profile.json`` and ``train_profile_<n>.txt``).

Runs: every configuration is a whole ``otshare.train.train(config, out)`` call in its *own child
process* (so peak memories do not mix and every run pays its own start-up and compilation), with
``sharing="ot"`` (the default rule; sliced SW_1), ``share_with="random"``, default ``SACConfig``
(batch 256, buffer 10k), ``eval_every = E`` agent steps,
``eval_episodes = 3``, and ``3 E`` agent steps per agent (full: ``E = 200``, quick: ``E = 20``, with
``learning_starts = E``: the first window holds the random-action warm-up and the compilation). Tasks: the multi-colour tasks ``multicolor_task_labels(n)`` for n = 2, 4,
6; 12 tasks are ``multicolor_task_labels(6)`` twice (each colour twice, so two agents share every
task: same room of 6 goals, the one rule of the thesis is untouched).

Figures per run:

* ``wall_s``: the whole ``train`` call (init, compile, training, evaluations, checkpoints, CSV).
* ``agent_updates``: self + share updates of all agents (2 per agent per update round).
* ``agent_updates_per_s`` and ``env_steps_per_s``: over the whole run (``wall_s``).
* ``steady_ms_per_agent_update``: loop-body time (the ``wall_time_s`` column of ``metrics.csv``, i.e.
  ``RunState.elapsed``, which excludes evaluation and checkpoints) between the evaluations at ``E``
  and ``3 E`` agent steps, where every round updates, divided by the agent-updates in between; this
  is the cost that scales a long run, and the one whose flatness in ``n`` is the target.
* ``peak_rss_mib``: ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of the child at its end.

Targets: steady time per agent-update flat within 20% from 2 to 12 tasks (max over n / min over
n - 1 <= 0.2); peak memory of the 6-task run under 1.5 GiB.

``--profile N ...`` runs an instrumented copy of the run (in the same process, one run per N): the
trainer's own ``state.init_state`` and ``replay.run_replay``, with timing wrappers around the functions it calls
(the round's ``act_all`` and jitted steps with ``block_until_ready``; ``env.step`` / ``env.reset``;
``add``; ``sample``; ``needs.feature_values``; the sharing rule; ``evaluate``; ``save_state``) so that a
round's time is split into sections, plus a cProfile of a second run. This is measurement only:
nothing of ``src/`` is changed (the wrappers are set on the module objects of this process).
"""

from __future__ import annotations

import argparse
import cProfile
import csv
import io
import json
import os

from otshare.experiments.runner import SINGLE_THREAD_XLA  # imports no JAX

# As `otshare train` runs, unless XLA_FLAGS is set already.
os.environ.setdefault("XLA_FLAGS", SINGLE_THREAD_XLA)
import pstats
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_update import result_header, write_result  # noqa: E402

FLAT_TARGET = 0.20
MEMORY_TARGET_MIB = 1.5 * 1024
TASK_COUNTS = (2, 4, 6, 12)


def task_labels(n: int) -> tuple[str, ...]:
    from otshare.experiments.presets import multicolor_task_labels

    if n <= 6:
        return multicolor_task_labels(n)
    base = multicolor_task_labels(6)
    return tuple(base[i % 6] for i in range(n))


def make_config(n: int, eval_every: int, learning_starts: int, sharing: str = "ot",
                eval_episodes: int = 3):
    import dataclasses

    from otshare.agents.sac import SACConfig
    from otshare.config import TrainConfig

    sac = dataclasses.replace(SACConfig(), learning_starts=learning_starts)
    return TrainConfig(tasks=task_labels(n), sharing=sharing, seed=0,
                       total_steps=3 * eval_every * n, eval_every=eval_every,
                       eval_episodes=eval_episodes, sac=sac)


# --------------------------------------------------------------------------- one run (child)
def child(n: int, eval_every: int, learning_starts: int) -> dict:
    from otshare.train import train

    config = make_config(n, eval_every, learning_starts)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = train(config, Path(tmp) / "run", progress=False)
        wall = time.perf_counter() - t0
        with (out / "metrics.csv").open() as fh:
            rows = list(csv.DictReader(fh))
    elapsed = {int(r["agent_step"]): float(r["wall_time_s"]) for r in rows}
    agent_steps = config.agent_steps
    update_rounds = agent_steps - learning_starts + 1  # updates from step learning_starts on
    steady_rounds = 2 * eval_every
    steady_s = elapsed[3 * eval_every] - elapsed[eval_every]
    return {
        "n_tasks": n,
        "agent_steps": agent_steps,
        "env_steps": agent_steps * n,
        "eval_every": eval_every,
        "learning_starts": learning_starts,
        "wall_s": wall,
        "loop_body_s": elapsed[agent_steps],
        "agent_updates": 2 * n * update_rounds,
        "agent_updates_per_s": 2 * n * update_rounds / wall,
        "env_steps_per_s": agent_steps * n / wall,
        "steady_ms_per_round": 1e3 * steady_s / steady_rounds,
        "steady_ms_per_agent_update": 1e3 * steady_s / (2 * n * steady_rounds),
        "steady_env_steps_per_s": n * steady_rounds / steady_s,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "loadavg_end": os.getloadavg(),
    }


def run_child(n: int, eval_every: int, learning_starts: int, env_extra: dict | None = None) -> dict:
    env = dict(os.environ, **(env_extra or {}))
    cmd = [sys.executable, __file__, "--child", str(n), str(eval_every), str(learning_starts)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"child for {n} tasks failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool, env_extra: dict | None = None) -> dict:
    eval_every, learning_starts = (20, 20) if quick else (200, 200)
    load_before = os.getloadavg()
    runs = [run_child(n, eval_every, learning_starts, env_extra) for n in TASK_COUNTS]
    load_after = os.getloadavg()
    per_update = [r["steady_ms_per_agent_update"] for r in runs]
    growth = max(per_update) / min(per_update) - 1.0
    six = next(r for r in runs if r["n_tasks"] == 6)
    targets = [
        {"name": "steady ms per agent-update, max/min over 2, 4, 6, 12 tasks - 1",
         "value": growth, "target": FLAT_TARGET, "met": growth <= FLAT_TARGET},
        {"name": "peak RSS of the 6-task run (MiB)", "value": six["peak_rss_mib"],
         "target": MEMORY_TARGET_MIB, "met": six["peak_rss_mib"] < MEMORY_TARGET_MIB},
    ]
    return {
        **result_header("train_throughput", "python benchmarks/train_throughput.py", quick),
        "env_extra": env_extra or {},
        "setup": "one child process per run; sharing=ot (sliced), share_with=random, default "
                 "SACConfig; eval_every=E, 3E agent steps, eval_episodes=3; 12 tasks = "
                 "multicolor_task_labels(6) twice",
        "loadavg_before": load_before,
        "loadavg_after": load_after,
        "runs": runs,
        "per_update_growth": growth,
        "targets": targets,
    }


def print_table(res: dict) -> None:
    print(f"whole train() runs, one child process each ({res['date']}; {res['setup']})")
    if res["env_extra"]:
        print(f"environment: {res['env_extra']}")
    print(f"| {'tasks':>5s} | {'env steps':>9s} | {'wall s':>6s} | {'updates/s':>9s} | "
          f"{'env steps/s':>11s} | {'steady ms/round':>15s} | {'steady ms/update':>16s} | "
          f"{'peak RSS MiB':>12s} |")
    print(f"|{'-' * 7}|{'-' * 11}|{'-' * 8}|{'-' * 11}|{'-' * 13}|{'-' * 17}|{'-' * 18}|{'-' * 14}|")
    for r in res["runs"]:
        print(f"| {r['n_tasks']:5d} | {r['env_steps']:9d} | {r['wall_s']:6.1f} | "
              f"{r['agent_updates_per_s']:9.0f} | {r['env_steps_per_s']:11.0f} | "
              f"{r['steady_ms_per_round']:15.2f} | {r['steady_ms_per_agent_update']:16.3f} | "
              f"{r['peak_rss_mib']:12.0f} |")
    print(f"loadavg {res['loadavg_before'][0]:.2f} -> {res['loadavg_after'][0]:.2f}")
    print("targets:")
    for t in res["targets"]:
        print(f"  {'MET ' if t['met'] else 'MISS'} {t['name']}: {t['value']:.3f} (target {t['target']})")


# --------------------------------------------------------------------------- profiling
class Sections:
    """Accumulated seconds and calls per named section."""

    def __init__(self):
        self.t: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, name, fn, block=False):
        import functools

        import jax

        @functools.wraps(fn)  # keeps attributes callers read, e.g. a sharing rule's `needs`
        def wrapped(*args, **kwargs):
            t = time.perf_counter()
            out = fn(*args, **kwargs)
            if block:
                jax.block_until_ready(out)
            self.t[name] = self.t.get(name, 0.0) + time.perf_counter() - t
            self.calls[name] = self.calls.get(name, 0) + 1
            return out

        return wrapped


def profile_run(n: int, eval_every: int, learning_starts: int, use_cprofile: bool) -> dict:
    """One instrumented run (see the module docstring); returns the section split."""
    from otshare.train import acting, needs, replay, round as rnd, run_dir, state as run_state

    config = make_config(n, eval_every, learning_starts)
    sec = Sections()
    saved = {(mod, name): getattr(mod, name) for mod, name in
             ((replay, "replay_steps"), (acting, "add"), (rnd, "sample"), (needs, "feature_values"),
              (replay, "evaluate"), (replay, "save_state"), (run_dir, "write_rows"),
              (replay, "rule_of"))}
    try:
        def replay_steps(module):  # the round's jitted calls, blocked and timed (not evaluation's)
            steps = saved[(replay, "replay_steps")](module)
            return steps._replace(
                act_all=sec.wrap("act (act_all, blocked)", steps.act_all, block=True),
                self_step=sec.wrap("jitted self step", steps.self_step, block=True),
                share_step=sec.wrap("jitted self+share step", steps.share_step, block=True),
                share_only=sec.wrap("jitted share step (after the rule)", steps.share_only,
                                    block=True))

        replay.replay_steps = replay_steps
        acting.add = sec.wrap("buffer add", saved[(acting, "add")])
        rnd.sample = sec.wrap("buffer sample", saved[(rnd, "sample")])
        needs.feature_values = sec.wrap("features (uint8 -> float32)",
                                        saved[(needs, "feature_values")])
        replay.save_state = sec.wrap("checkpoint", saved[(replay, "save_state")])
        run_dir.write_rows = sec.wrap("csv", saved[(run_dir, "write_rows")])

        class TimedRule:  # the run's rule, its calls timed
            def __init__(self, rule, name):
                self.rule, self.needs = rule, rule.needs
                self.features = getattr(rule, "features", "obs")
                self.init_state, self.needs_now = rule.init_state, rule.needs_now
                self.call = sec.wrap(f"sharing rule ({name})", rule.__call__)

            def __call__(self, inputs, state, rng):
                return self.call(inputs, state, rng)

        replay.rule_of = lambda config: TimedRule(saved[(replay, "rule_of")](config),
                                                  config.sharing)
        replay.evaluate = sec.wrap("evaluation", saved[(replay, "evaluate")])
        with tempfile.TemporaryDirectory() as tmp:
            paths = run_dir.RunPaths(Path(tmp) / "run")
            paths.root.mkdir()
            t0 = time.perf_counter()
            state, labels = run_state.init_state(config, None)
            t_init = time.perf_counter() - t0
            for env in state.envs:
                env.step = sec.wrap("env.step", env.step)
                env.reset = sec.wrap("env.reset", env.reset)
            prof = cProfile.Profile() if use_cprofile else None
            t1 = time.perf_counter()
            if prof:
                prof.enable()
            state = replay.run_replay(config, paths, state, labels, False, None, None)
            if prof:
                prof.disable()
            t_run = time.perf_counter() - t1
    finally:
        for (mod, name), fn in saved.items():
            setattr(mod, name, fn)
    accounted = sum(sec.t.values())
    out = {
        "n_tasks": n,
        "agent_steps": config.agent_steps,
        "learning_starts": learning_starts,
        "init_s": t_init,
        "run_s": t_run,
        "loop_body_s": state.elapsed,
        "sections_s": dict(sorted(sec.t.items(), key=lambda kv: -kv[1])),
        "calls": sec.calls,
        "unaccounted_s (python loop, metric sums, progress)": t_run - accounted,
    }
    if prof:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(40)
        out["cprofile_top_cumulative"] = s.getvalue()
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(30)
        out["cprofile_top_tottime"] = s.getvalue()
    return out


def profile(task_counts: list[int], quick: bool) -> dict:
    eval_every, learning_starts = (20, 20) if quick else (400, 400)
    results = []
    for n in task_counts:
        timed = profile_run(n, eval_every, learning_starts, use_cprofile=False)
        prof = profile_run(n, eval_every, learning_starts, use_cprofile=True)
        timed["cprofile_top_cumulative"] = prof["cprofile_top_cumulative"]
        timed["cprofile_top_tottime"] = prof["cprofile_top_tottime"]
        results.append(timed)
    return {
        **result_header("train_profile", "python benchmarks/train_throughput.py --profile "
                        + " ".join(map(str, task_counts)), quick),
        "loadavg": os.getloadavg(),
        "runs": results,
    }


def print_profile(res: dict) -> None:
    for r in res["runs"]:
        print(f"\n{r['n_tasks']} tasks, {r['agent_steps']} agent steps (learning_starts "
              f"{r['learning_starts']}); run_replay {r['run_s']:.1f} s, init {r['init_s']:.1f} s")
        print(f"| {'section':36s} | {'s':>7s} | {'% of run':>9s} | {'calls':>6s} | {'ms/call':>8s} |")
        print(f"|{'-' * 38}|{'-' * 9}|{'-' * 11}|{'-' * 8}|{'-' * 10}|")
        for name, t in r["sections_s"].items():
            c = r["calls"][name]
            print(f"| {name:36s} | {t:7.2f} | {100 * t / r['run_s']:8.1f}% | {c:6d} | "
                  f"{1e3 * t / c:8.3f} |")
        u = r["unaccounted_s (python loop, metric sums, progress)"]
        print(f"| {'rest (python loop, metric sums)':36s} | {u:7.2f} | {100 * u / r['run_s']:8.1f}% |"
              f" {'':6s} | {'':8s} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke run (< 1 min)")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--profile", type=int, nargs="+", metavar="N",
                        help="instrumented runs with these task counts instead of the benchmark")
    parser.add_argument("--blas-threads", type=int, default=None,
                        help="EXPERIMENT: set OPENBLAS_NUM_THREADS in the child runs")
    parser.add_argument("--child", type=int, nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(*args.child)))
        return
    if args.profile:
        res = profile(args.profile, args.quick)
        print_profile(res)
        out = args.out or Path("benchmarks/results/train_profile.json")
        write_result(out, res)
        for r in res["runs"]:
            (out.parent / f"train_profile_{r['n_tasks']}.txt").write_text(
                r["cprofile_top_tottime"] + "\n" + r["cprofile_top_cumulative"])
        return
    env_extra = None if args.blas_threads is None else {"OPENBLAS_NUM_THREADS": str(args.blas_threads)}
    res = run(args.quick, env_extra)
    print_table(res)
    default = "train_throughput.json" if env_extra is None else \
        f"train_throughput_blas{args.blas_threads}.json"
    write_result(args.out or Path("benchmarks/results") / default, res)


if __name__ == "__main__":
    main()
