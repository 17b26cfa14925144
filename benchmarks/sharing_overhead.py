"""Time of a training round with the ``ot``, ``cds`` and relabelling rules against ``full`` (issues 5, 12).

Run from the repository root::

    .venv/bin/python benchmarks/sharing_overhead.py           # full run, about 2-3 minutes
    .venv/bin/python benchmarks/sharing_overhead.py --quick   # smoke run, under 1 minute

It prints a table and writes ``benchmarks/results/sharing_overhead.json``.

What is timed: rounds of the *real trainer loop*, ``otshare.train.replay.run_replay``, nothing re-implemented
and nothing subtracted. For each number of tasks (2 and 6, the thesis's multi-colour tasks of
``otshare.experiments.presets.multicolor_task_labels``, default ``SACConfig``: batch 256, buffer
10k, learning_starts 400; one-step returns unless ``--n-step N``) two run states are built with ``state.init_state``, one with
``sharing="full"`` and one with ``sharing="ot"`` (default ``OTConfig``: sliced SW_1 on the
flattened observations, 50 fresh directions per update, host NumPy), identical otherwise (same
seed). Each is first advanced past ``learning_starts`` plus a few update rounds (this compiles the
jitted steps). Then segments of ``rounds`` rounds are run alternately for the two rules, in a random
order each repeat, by calling ``replay.run_replay`` with ``total_steps`` raised by one segment; the time of a
segment is the growth of ``RunState.elapsed``, which ``replay.run_replay`` accumulates over the loop body (act,
env step, buffer add, sampling, sharing rule, jitted self + share update, metric sums) and which
leaves out the evaluation and checkpoint that ``replay.run_replay`` does when a segment ends (with
``eval_episodes=1``; they are not part of a round). A round is one env step of every agent plus its
self and share update (``share_with="random"``: one share update per agent per round).

The ``ot`` overhead is the median over repeats of the within-repeat ratio
``time(ot segment) / time(full segment) - 1`` (paired, so load from other processes on this shared
machine hits both alike). The host time of the rule itself is also timed alone (``n`` calls of the
rule on batches of the same shape, as ``replay.run_replay`` makes them) to explain the difference.

Two settings, each for 2 and 6 tasks: this process as it is started (on this machine it may use
both CPUs, as a single ``otshare train`` does, so the ``ot`` round computes the rule on the host
while XLA runs the self update: ``otshare.train.steps.overlap_rule``), and a child process pinned
to one CPU before JAX starts, as every worker of ``otshare reproduce`` is, where the round makes
one fused call instead. Each case records its CPUs and ``rule_overlapped``.

The same is measured for ``cds`` (its round makes the self update first, then the receivers'
Q-values on their own and shared batches, the per-sample quantile on the host, and the share
updates: ``round.update_round``) and for ``full`` with ``share_reward="relabel"`` (each step's
relabel info stored, the receivers' reward functions applied to every shared batch); each has its
own within-repeat ratio to ``full``.

And for ``align`` (issue 18): its round makes the self update, then the receivers' critic
gradients on their own, a second own and the shared (labelled) batch, and the share updates;
``align@8`` measures those gradients every 8th round only and reuses each pair's last cosines
between (``--align.every 8``), so 7 rounds in 8 cost what a ``full`` round does.

And for ``agree``: its round makes the self update, then the receivers' TD errors on their own
and the shared (labelled) batches (forward passes of the critics and the policy), the
per-sample quantile on the host, and the share updates.

Targets: ``ot`` adds at most 10% to a ``full`` sharing round, for 2 and for 6 tasks (reported for
both settings); so do ``cds`` and ``relabel`` (issue 12), and ``align`` (issue 18).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess

from otshare.experiments.runner import SINGLE_THREAD_XLA  # imports no JAX

# As `otshare train` runs, unless XLA_FLAGS is set already.
os.environ.setdefault("XLA_FLAGS", SINGLE_THREAD_XLA)
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_update import machine, result_header, write_result  # noqa: E402

TARGET = 0.10


ARMS = ("full", "ot", "ot@partners", "cds", "full+relabel", "align", "align@8", "agree")
"""The rules timed; ``full`` is the baseline of every ratio. ``align@M`` is the rule with
``--align.every M`` (the gradients measured every M-th round), ``ot@partners`` the ot rule
with ``--ot.normalise partners``."""
N_STEP = 1
"""The learner's n-step returns (``--n-step``; 1 is SACConfig's default, ``sac-stable`` takes 3:
relabelling then recomputes each row's return from its summed steps' records)."""


def _config(n_tasks: int, arm: str, agent_steps: int):
    from otshare.agents.config import SACConfig
    from otshare.config import TrainConfig
    from otshare.experiments.presets import multicolor_task_labels

    from otshare.sharing import AlignConfig, OTConfig

    rule, _, label = arm.partition("+")
    rule, _, option = rule.partition("@")
    every = int(option) if option.isdigit() else 1
    normalise = option if option and not option.isdigit() else "none"
    labels = multicolor_task_labels(n_tasks)
    return TrainConfig(tasks=labels, sharing=rule, share_reward=label or "source", seed=0,
                       total_steps=agent_steps * n_tasks, eval_every=10**9, eval_episodes=1,
                       align=AlignConfig(every=every), ot=OTConfig(normalise=normalise),
                       sac=SACConfig(n_step=N_STEP))


def rule_host_time(n_tasks: int, repeats: int) -> dict:
    """Seconds of one round's rule call: all ``n`` pairs of (256, 147) float32 batches at once."""
    from otshare.sharing import OTConfig, decide, make_rule, rule_inputs

    rng = np.random.default_rng(0)
    b = 256
    fa = rng.integers(0, 6, (n_tasks, b, 147)).astype(np.float32)
    fp = rng.integers(0, 6, (n_tasks, b, 147)).astype(np.float32)
    fn = rng.integers(0, 6, (n_tasks, b, 147)).astype(np.float32)
    inputs = rule_inputs(fa, fp, fn)
    out = {}
    for name in ("full", "ot"):
        rule = make_rule(name, OTConfig() if name == "ot" else None)
        decide(rule, inputs, rng)
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(20):
                decide(rule, inputs, rng)
            ts.append((time.perf_counter() - t) / 20)
        out[name] = float(np.median(ts))
    return out


def measure(n_tasks: int, rounds: int, repeats: int, warm_rounds: int, seed: int = 0) -> dict:
    from otshare.train import replay, run_dir, state as run_state, steps, tasks

    states = {}
    tmp = tempfile.TemporaryDirectory()
    learning_starts = None
    for arm in ARMS:
        # any budget past learning_starts: a budget with no update is refused (config checks)
        cfg = _config(n_tasks, arm, 10**6)
        learning_starts = cfg.sac.learning_starts
        relabel = tasks.relabel_of(cfg)
        state, labels = run_state.init_state(cfg, relabel)
        paths = run_dir.RunPaths(Path(tmp.name) / arm)
        paths.root.mkdir(parents=True)
        step = learning_starts + warm_rounds
        cfg = _config(n_tasks, arm, step)
        state = replay.run_replay(cfg, paths, state, labels, False, None, relabel)
        states[arm] = [state, labels, paths, step, relabel]
    rng = np.random.default_rng(seed)
    names = list(states)
    samples = {name: [] for name in names}
    load_before = os.getloadavg()
    for _ in range(repeats):
        for i in rng.permutation(len(names)):
            name = names[i]
            state, labels, paths, step, relabel = states[name]
            step += rounds
            cfg = _config(n_tasks, name, step)
            before = state.elapsed
            state = replay.run_replay(cfg, paths, state, labels, False, None, relabel)
            samples[name].append((state.elapsed - before) / rounds)
            states[name] = [state, labels, paths, step, relabel]
    load_after = os.getloadavg()
    tmp.cleanup()
    overhead = [o / f - 1.0 for o, f in zip(samples["ot"], samples["full"])]
    others = {arm: float(np.median([o / f - 1.0 for o, f in zip(samples[arm], samples["full"])]))
              for arm in ARMS if arm not in ("full", "ot")}
    host = rule_host_time(n_tasks, 5)
    return {
        "n_tasks": n_tasks,
        "cpus": sorted(os.sched_getaffinity(0)),
        "rule_overlapped": steps.overlap_rule(),
        "rounds_per_segment": rounds,
        "repeats": repeats,
        "warm_rounds_after_learning_starts": warm_rounds,
        "full_ms_per_round": 1e3 * float(np.median(samples["full"])),
        "ot_ms_per_round": 1e3 * float(np.median(samples["ot"])),
        "full_ms_samples": [1e3 * s for s in samples["full"]],
        "ot_ms_samples": [1e3 * s for s in samples["ot"]],
        "ot_overhead": float(np.median(overhead)),
        "ot_overhead_samples": overhead,
        "ms_per_round": {arm: 1e3 * float(np.median(samples[arm])) for arm in ARMS},
        "overhead_vs_full": {"ot": float(np.median(overhead)), **others},
        "rule_host_ms_per_round": {k: 1e3 * v for k, v in host.items()},
        "loadavg_before": load_before,
        "loadavg_after": load_after,
    }


def measure_all(quick: bool) -> list[dict]:
    rounds, repeats, warm = (20, 3, 5) if quick else (100, 9, 20)
    return [measure(n, rounds, repeats, warm) for n in (2, 6)]


def run_pinned_child(quick: bool) -> list[dict]:
    """The same measurement in a child process pinned to one CPU, as a sweep worker runs."""
    cmd = ([sys.executable, __file__, "--pinned-child", "--arms", ",".join(ARMS),
            "--n-step", str(N_STEP)] + (["--quick"] if quick else []))
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _setting(case: dict) -> str:
    if case["rule_overlapped"]:
        return f"{len(case['cpus'])} CPUs, rule overlapped with the self update"
    return f"{len(case['cpus'])} CPU, one fused call (as a sweep worker)"


def run(quick: bool) -> dict:
    cases = measure_all(quick)
    if len(os.sched_getaffinity(0)) >= 2:
        cases += run_pinned_child(quick)
    targets = [
        {"name": f"{arm} round time / full round time - 1, {c['n_tasks']} tasks, {_setting(c)}",
         "value": v, "target": TARGET, "met": v <= TARGET}
        for c in cases for arm, v in c["overhead_vs_full"].items()
    ]
    return {
        **result_header("sharing_overhead", "python benchmarks/sharing_overhead.py", quick),
        "method": "RunState.elapsed growth over segments of replay.run_replay (loop body only; the "
                  "evaluation/checkpoint at segment end excluded), full and ot interleaved",
        "tasks": "multicolor_task_labels(n), default SACConfig (n_step below) and OTConfig, "
                 "share_with=random",
        "n_step": N_STEP,
        "cases": cases,
        "targets": targets,
    }


def print_table(res: dict) -> None:
    print(f"training round time, ot vs full sharing ({res['date']}; {res['method']})")
    print(f"| {'tasks':>5s} | {'CPUs':>4s} | {'ot overlapped':>13s} | "
          + " | ".join(f"{a + ' ms':>16s}" for a in ARMS)
          + f" | {'rule host ms/round (full, ot)':>29s} | {'loadavg':>11s} |")
    print("|" + "|".join("-" * w for w in (7, 6, 15) + (18,) * len(ARMS) + (31, 13)) + "|")
    for c in res["cases"]:
        h = c["rule_host_ms_per_round"]
        ov = c["overhead_vs_full"]
        cells = [f"{c['ms_per_round'][a]:6.2f}" + ("" if a == "full" else f" ({100 * ov[a]:+5.1f}%)")
                 for a in ARMS]
        print(f"| {c['n_tasks']:5d} | {len(c['cpus']):4d} | {str(c['rule_overlapped']):>13s} | "
              + " | ".join(f"{x:>16s}" for x in cells)
              + f" | {h['full']:13.3f}, {h['ot']:13.3f} | "
              f"{c['loadavg_before'][0]:4.2f}->{c['loadavg_after'][0]:4.2f} |")
    print("targets:")
    for t in res["targets"]:
        print(f"  {'MET ' if t['met'] else 'MISS'} {t['name']}: {100 * t['value']:.1f}% "
              f"(target <= {100 * t['target']:.0f}%)")


def main() -> None:
    global ARMS, N_STEP
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke run (< 1 min)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/sharing_overhead.json"))
    parser.add_argument("--exp-rule", action="store_true",
                        help="EXPERIMENT: time the rule loop against a batched prototype and exit")
    parser.add_argument("--pinned-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--arms", default=",".join(ARMS),
                        help="the rules to time, comma-separated (full and ot always): "
                             + ", ".join(ARMS))
    parser.add_argument("--n-step", type=int, default=N_STEP,
                        help="the learner's n-step returns (sac-stable: 3)")
    args = parser.parse_args()
    N_STEP = args.n_step
    ARMS = tuple(dict.fromkeys(["full", "ot"] + args.arms.split(",")))
    if args.pinned_child:  # before JAX starts: XLA sizes its thread pool from the allowed CPUs
        os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})
        print(json.dumps(measure_all(args.quick)))
        return
    if args.exp_rule:
        res = {"experiment": "exp_compare_rule", "date": _dt.datetime.now(_dt.timezone.utc)
               .isoformat(timespec="seconds"), "machine": machine(), "loadavg": os.getloadavg(),
               "ms_per_round": {str(n): exp_compare_rule(n) for n in (2, 6)}}
        print(json.dumps(res["ms_per_round"], indent=1))
        write_result(args.out.with_name("sharing_rule_experiment.json"), res)
        return
    res = run(args.quick)
    print_table(res)
    write_result(args.out, res)



# --------------------------------------------------------------------------- EXPERIMENT (not otshare)
def exp_batched_sliced_weights(fa, fp, fn, rng, n_projections=50, max_weight=1.0):
    """EXPERIMENT: the ot rule's sliced SW_1 weights of all n pairs of a round in one batched call.

    Same distance as ``otshare.sharing`` (fresh unit directions per pair, shared by D_self and
    D_share; SW_1 of equal-size uniform sets = mean |sorted difference|), but the own is
    projected once (3 projections and sorts per pair instead of 4) and all pairs go through one
    batched matmul and one sort instead of ``2 n`` Python-level kernel calls. Directions come from
    one ``standard_normal`` draw for the round, so the random stream differs from the loop's.
    """
    n, _, d = fa.shape
    theta = rng.standard_normal((n, d, n_projections), dtype=np.float32)
    theta /= np.linalg.norm(theta, axis=1, keepdims=True)
    pa = np.sort(fa @ theta, axis=1)
    pp = np.sort(fp @ theta, axis=1)
    pn = np.sort(fn @ theta, axis=1)
    d_self = np.abs(pa - pp).mean(axis=(1, 2), dtype=np.float64)
    d_share = np.abs(pa - pn).mean(axis=(1, 2), dtype=np.float64)
    w = np.where(d_share > 0, np.clip(d_self / np.where(d_share > 0, d_share, 1), 0, max_weight),
                 max_weight)
    return w, d_self, d_share


def exp_compare_rule(n_tasks: int, repeats: int = 7) -> dict:
    """EXPERIMENT: ms per round of the rule loop as ``replay.run_replay`` calls it vs the batched prototype."""
    from otshare.sharing import OTConfig, decide, make_rule, rule_inputs

    rng = np.random.default_rng(0)
    b = 256
    fa, fp, fn = (rng.integers(0, 6, (n_tasks, b, 147)).astype(np.float32) for _ in range(3))
    rule = make_rule("ot", OTConfig())

    def loop_rule():
        for i in range(n_tasks):
            decide(rule, rule_inputs(fa[i:i + 1], fp[i:i + 1], fn[i:i + 1]), rng)

    def batched():
        exp_batched_sliced_weights(fa, fp, fn, rng)

    out = {"loop": [], "batched": []}
    for f in (loop_rule, batched):
        f()
    for _ in range(repeats):
        for name, f in (("loop", loop_rule), ("batched", batched)):
            t = time.perf_counter()
            for _ in range(20):
                f()
            out[name].append(1e3 * (time.perf_counter() - t) / 20)
    return {k: float(np.median(v)) for k, v in out.items()}


if __name__ == "__main__":
    main()
