"""The same comparison on the fused path and on the host (python) path, side by side.

Run from the repository root::

    .venv/bin/python benchmarks/fused_compare.py speed          # traps, 5 rules x 5 seeds
    .venv/bin/python benchmarks/fused_compare.py equivalence    # families and traps, 10 seeds
    .venv/bin/python benchmarks/fused_compare.py update         # the fused update, FLOP floor
    .venv/bin/python benchmarks/fused_compare.py speed --quick  # a smoke run, a few minutes

Each writes ``benchmarks/results/fused_<what>.json`` and prints a table.

**speed**: one ``otshare compare`` of the ``traps`` suite (rules none, full, ot, cds, align;
``--no-matched``, as the target names them) with ``--engine python``, then the same command
with the default engine (the fused path where a run has a JAX form: align has none and runs
on the host both times), each a child process of this one, one after the other on a machine
that runs nothing else; the whole comparison's wall time each way and their ratio. Every run's
budget is ``--steps`` per task (default 3000, a fifth of the suite's 15k, so that both ways
fit in about half an hour on 2 cores; the per-run costs that do not grow with the steps,
process start and compilation, weigh more at this budget than at 15k).

**update**: the fused round of ``none`` on the ``traps`` tasks (4 tasks, ``sac-stable``, batch
256) with ``S`` seeds on the vmapped axis (1 and 5), every round an update, one XLA thread: its
time per agent-update (round time / (4 S)) against the SAC update's FLOP floor, the sum of its
matrix products' single-thread NumPy times (``benchmarks/sac_update.py``'s ``gemm_rates``; the
same floor its table reports); and the same round without updates (acting, rooms, buffer).
Also the process's peak memory (its largest program: 5 seeds x 4 tasks, buffers of 10k rows).

**equivalence**: the per-rule AUC of the two paths over ``--seeds`` seeds (default 10) on
``families`` and ``traps``, for the rules with a JAX form (none, full, ot, cds, and oracle on
families); the difference of the mean AUC (fused - python) with its 95% stratified bootstrap
interval (:func:`otshare.experiments.aggregate.bootstrap_groups`, tasks as strata), and whether
the interval lies inside the +/-0.02 margin. The two paths draw different random numbers (the
fused path's come from JAX keys), so they agree in distribution at best: the margin is a
statement about means over seeds, not about single runs. Budget, seeds and margin were fixed
before either path's results were seen.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
OTSHARE = [str(Path(sys.executable).with_name("otshare"))]
MARGIN = 0.02
SPEED_RULES = "none,full,ot,cds,align"
EQUIVALENCE_RULES = {"families": "none,full,ot,cds,oracle", "traps": "none,full,ot,cds"}


def compare(suite: str, rules: str, seeds: int, steps: int, engine: str, out: Path) -> float:
    """One ``otshare compare`` in a child process; its wall time in seconds."""
    if out.exists():
        shutil.rmtree(out)
    n_tasks = 4  # families and traps
    command = OTSHARE + ["compare", "--suite", suite, "--rules", rules, "--no-matched",
                         "--seeds", str(seeds), "--total-steps", str(steps * n_tasks),
                         "--engine", engine, "--out", str(out), "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"{' '.join(command)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall


def per_run_auc(out: Path) -> dict[str, np.ndarray]:
    """Each rule's AUC per (seed, task) from a comparison's compare.json."""
    arms = json.loads((out / "compare.json").read_text())["results"]["arms"]
    return {rule: np.asarray(arm["auc_per_run"], float) for rule, arm in arms.items()}


def speed(args) -> dict:
    seeds, steps = (2, 600) if args.quick else (args.seeds or 5, args.steps)
    out = Path(args.out)
    walls = {}
    for engine in ("python", "auto"):
        walls[engine] = compare("traps", SPEED_RULES, seeds, steps, engine, out / f"traps-{engine}")
        print(f"traps, {engine}: {walls[engine]:.0f} s", flush=True)
    return {"suite": "traps", "rules": SPEED_RULES, "seeds": seeds, "steps_per_task": steps,
            "wall_s": walls, "speed_up": walls["python"] / walls["auto"]}


def equivalence(args) -> dict:
    from otshare.experiments.aggregate import bootstrap_groups

    seeds, steps = (3, 600) if args.quick else (args.seeds or 10, args.steps)
    out = Path(args.out)
    suites = {}
    for suite in args.suites.split(","):
        rules = EQUIVALENCE_RULES[suite]
        aucs, walls = {}, {}
        for engine in ("python", "auto"):
            where = out / f"{suite}-{engine}"
            walls[engine] = compare(suite, rules, seeds, steps, engine, where)
            aucs[engine] = per_run_auc(where)
            print(f"{suite}, {engine}: {walls[engine]:.0f} s", flush=True)
        rows = {}
        for rule in rules.split(","):
            fused, host = aucs["auto"][rule], aucs["python"][rule]
            ci = bootstrap_groups([fused, host], lambda g: g[0].mean() - g[1].mean())
            rows[rule] = {"fused": float(fused.mean()), "python": float(host.mean()),
                          "difference": ci.estimate, "low": ci.low, "high": ci.high,
                          "inside_margin": bool(-MARGIN <= ci.low and ci.high <= MARGIN)}
        suites[suite] = {"rules": rows, "wall_s": walls,
                         "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    return {"seeds": seeds, "steps_per_task": steps, "margin": MARGIN, "suites": suites}


def update(args) -> dict:
    import dataclasses

    import os

    from otshare.experiments.runner import SINGLE_THREAD_XLA

    os.environ.setdefault("XLA_FLAGS", SINGLE_THREAD_XLA)  # before JAX starts: one thread
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import jax
    import jax.numpy as jnp
    from sac_update import gemm_rates

    from otshare.experiments.suites import get_suite
    from otshare.train.fused.program import build_program, init_carries
    from otshare.train.fused.run import fused_settings

    config = dataclasses.replace(get_suite("traps").train_config(), sharing="none")
    base = fused_settings(config)
    warm, rounds = 300, (30 if args.quick else 200)
    out = {}
    for seeds in (1, 5):
        for label, starts in (("updates", warm), ("no updates", 10**9)):
            settings = dataclasses.replace(base, hp=dataclasses.replace(
                base.hp, learning_starts=starts))
            program = build_program(settings)
            carry = init_carries(settings, list(range(seeds)))
            carry, _ = program.window(carry, jnp.arange(warm, dtype=jnp.int32))
            carry, _ = program.window(carry, jnp.arange(warm, warm + rounds, dtype=jnp.int32))
            jax.block_until_ready(carry)  # compiled for this length: timed next
            t0 = time.perf_counter()
            carry, _ = program.window(carry, jnp.arange(warm + rounds, warm + 2 * rounds,
                                                        dtype=jnp.int32))
            jax.block_until_ready(carry)
            out[f"{label}, {seeds} seeds"] = (time.perf_counter() - t0) / rounds * 1e3
            print(f"{label}, {seeds} seeds: {out[f'{label}, {seeds} seeds']:.2f} ms/round",
                  flush=True)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        gemm = gemm_rates(args.quick)
    floor_ms = 1e3 * sum(g["numpy_s"] * g["count"] for g in gemm["shapes"])
    per_agent = {s: out[f"updates, {s} seeds"] / (4 * s) for s in (1, 5)}
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    return {"round_ms": out, "floor_ms": floor_ms, "per_agent_update_ms": per_agent,
            "over_floor": {s: v / floor_ms for s, v in per_agent.items()},
            "peak_rss_mib": peak}


def _table(what: str, result: dict) -> str:
    if what == "update":
        return "\n".join(
            f"{s} seed(s): {v:.3f} ms per agent-update, {result['over_floor'][s]:.2f}x the FLOP "
            f"floor ({result['floor_ms']:.3f} ms)" for s, v in result["per_agent_update_ms"].items()
        ) + f"\npeak memory {result['peak_rss_mib']:.0f} MiB"
    if what == "speed":
        w = result["wall_s"]
        return (f"traps ({result['rules']}) x {result['seeds']} seeds, {result['steps_per_task']}"
                f" steps per task: python path {w['python']:.0f} s, fused {w['auto']:.0f} s, "
                f"speed-up {result['speed_up']:.2f}x")
    lines = [f"{'suite':9} {'rule':7} {'python':>7} {'fused':>7} {'diff':>7}  95% CI"
             f"{'':12} inside +/-{MARGIN}"]
    for suite, s in result["suites"].items():
        for rule, r in s["rules"].items():
            lines.append(f"{suite:9} {rule:7} {r['python']:7.3f} {r['fused']:7.3f} "
                         f"{r['difference']:+7.3f}  [{r['low']:+.3f}, {r['high']:+.3f}]  "
                         f"{'yes' if r['inside_margin'] else 'no'}")
    return "\n".join(lines)


def _kept_suites(path: Path, result: dict) -> dict:
    """The suites an earlier equivalence file holds at the same seeds and steps, kept beside
    the ones just run (so a suite can be added without re-running the others)."""
    if not path.exists():
        return result
    old = json.loads(path.read_text())
    same = all(old.get(k) == result[k] for k in ("seeds", "steps_per_task", "margin"))
    if not same:
        return result
    kept = {name: s for name, s in old["suites"].items() if name not in result["suites"]}
    return {**result, "suites": {**kept, **result["suites"]}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", choices=("speed", "update", "equivalence"))
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--steps", type=int, default=3000, help="steps per task")
    parser.add_argument("--out", default="runs/bench-fused", help="the comparisons' folder")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--suites", default=",".join(EQUIVALENCE_RULES),
                        help="equivalence: which suites (a result file already holding others "
                             "at the same seeds and steps keeps them)")
    parser.add_argument("--json", default=None,
                        help="where the results go (default benchmarks/results/fused_<what>.json)")
    args = parser.parse_args()
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    result = {"speed": speed, "update": update, "equivalence": equivalence}[args.what](args)
    from otshare.provenance import machine_info

    result.update(started=started, machine=machine_info(), quick=args.quick,
                  command=" ".join(sys.argv))
    name = f"fused_{args.what}{'_quick' if args.quick else ''}.json"
    path = Path(args.json) if args.json else RESULTS / name
    result = _kept_suites(path, result) if args.what == "equivalence" else result
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(_table(args.what, result))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
