"""Steps per second of otshare's rooms next to MiniGrid's own ``MiniGrid-Empty-8x8-v0``, same run.

Every environment gets the same seeded sequence of random navigation actions (0 left, 1 right,
2 forward; valid in both action sets) for the same number of steps; an episode that ends is reset
inside the timed loop, as in training. Each repeat times every environment once, in a random order;
the median steps/s over repeats is reported, and the ratio to the baseline is the median over repeats
of the within-repeat ratio (paired, so load changes on a shared CPU cancel). Our tasks carry otshare's wrappers (image observation, three actions, agent info);
the baseline is ``gymnasium.make("MiniGrid-Empty-8x8-v0")`` as users get it (dict observation).

Target: each of our tasks is no slower than the baseline, i.e. median ratio >= 0.95 (the 5% allows
for timing noise between repeats on a shared CPU).

Usage::

    python benchmarks/envs.py [--steps 2000] [--repeats 30] [--out benchmarks/results/envs.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import time
from importlib.metadata import version
from typing import Any

import gymnasium as gym
import numpy as np

import otshare.envs  # noqa: F401  (registers the OTShare ids)

BASELINE = ("MiniGrid-Empty-8x8-v0", {})
OURS: list[tuple[str, dict[str, Any]]] = [
    ("OTShare/EmptyRoom-BottomRight-v0", {"size": 8}),  # same room as the baseline, centre start
    ("OTShare/EmptyRoom-TopLeft-v0", {}),
    ("OTShare/Room-Left-v0", {}),
    ("OTShare/MultiColorRoom-v0", {}),
    ("OTShare/MultiColorRoom-v0", {"n_goals": 6}),
]
TARGET_RATIO = 0.95


def label(env_id: str, kwargs: dict[str, Any]) -> str:
    """``id`` plus its non-default keyword arguments."""
    return env_id + "".join(f" {k}={v}" for k, v in kwargs.items())


def cpu_model() -> str:
    """The CPU model name from ``/proc/cpuinfo`` where there is one, else ``platform.machine()``."""
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def steps_per_second(env: gym.Env, actions: list[int]) -> float:
    """Time ``len(actions)`` steps of ``env`` (resets included) and return steps per second.

    The episode in progress continues from the previous call, so every call does comparable work.
    """
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def run(steps: int, repeats: int, seed: int = 0) -> dict[str, Any]:
    """Benchmark the baseline and our tasks; return the JSON-ready results.

    Each repeat times every environment once on the same ``steps`` actions, in a fresh random order;
    the ratio to the baseline is taken within each repeat (paired, so load changes on a shared CPU
    cancel) and its median over repeats is reported.
    """
    specs = [BASELINE, *OURS]
    envs = [gym.make(env_id, **kwargs) for env_id, kwargs in specs]
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 3, size=steps).tolist()
    for env in envs:  # warm-up
        env.reset(seed=seed)
        steps_per_second(env, actions[:1000])
    samples = np.zeros((repeats, len(specs)))
    for r in range(repeats):
        for i in rng.permutation(len(specs)):
            samples[r, i] = steps_per_second(envs[i], actions)
    ratios = samples / samples[:, :1]
    rows = [
        {
            "name": label(*spec),
            "median_steps_per_s": float(np.median(samples[:, i])),
            "min_steps_per_s": float(samples[:, i].min()),
            "max_steps_per_s": float(samples[:, i].max()),
            "ratio_to_baseline": float(np.median(ratios[:, i])),
        }
        for i, spec in enumerate(specs)
    ]
    targets = [
        {
            "name": f"{row['name']} steps/s / {BASELINE[0]} steps/s (median of paired ratios)",
            "value": row["ratio_to_baseline"],
            "target": TARGET_RATIO,
            "met": row["ratio_to_baseline"] >= TARGET_RATIO,
        }
        for row in rows[1:]
    ]
    return {
        "benchmark": "envs",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": {
            "platform": platform.platform(),
            "processor": cpu_model(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "gymnasium": version("gymnasium"),
            "minigrid": version("minigrid"),
        },
        "command": f"python benchmarks/envs.py --steps {steps} --repeats {repeats}",
        "steps": steps,
        "repeats": repeats,
        "actions": "uniform over {0 left, 1 right, 2 forward}, same sequence for every env",
        "baseline": BASELINE[0],
        "results": rows,
        "targets": targets,
    }


def print_table(result: dict[str, Any]) -> None:
    """Print the results as a plain table."""
    print(f"{result['steps']} steps x {result['repeats']} repeats, median steps/s ({result['date']})")
    print("ratio: median over repeats of (env steps/s) / (baseline steps/s) in the same repeat")
    print(f"{'environment':48s} {'median':>9s} {'min':>9s} {'max':>9s} {'ratio':>6s}")
    for row in result["results"]:
        print(
            f"{row['name']:48s} {row['median_steps_per_s']:9.0f} {row['min_steps_per_s']:9.0f} "
            f"{row['max_steps_per_s']:9.0f} {row['ratio_to_baseline']:6.2f}"
        )
    met = sum(t["met"] for t in result["targets"])
    print(f"targets met (ratio >= {TARGET_RATIO}): {met}/{len(result['targets'])}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2_000, help="steps per timed repeat")
    parser.add_argument("--repeats", type=int, default=30, help="timed repeats per environment")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("benchmarks/results/envs.json"))
    args = parser.parse_args()
    result = run(args.steps, args.repeats)
    print_table(result)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
