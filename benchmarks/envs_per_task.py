"""What several envs per task and a replay ratio below 1 buy: env steps per second of one run.

Run from the repository root::

    .venv/bin/python benchmarks/envs_per_task.py            # LavaGapS7, 16k steps, DQN
    .venv/bin/python benchmarks/envs_per_task.py --quick    # 4k steps: a smoke run

It prints a table and writes ``benchmarks/results/envs_per_task.json``.

Each row is one ``otshare train`` run (in this process) of ``--task`` alone with the DQN learner
(``DQNConfig`` defaults but 1000 random steps first), differing only in ``num_envs``,
``update_frequency`` and the encoder. Reported: the whole run's wall time (evaluations, 2 of 5
greedy episodes, and compilation included) and ``metrics.csv``'s last ``env_steps_per_s``
(training only). The baseline is the first row, one env and one update per env step (the
thesis's round); the ratio column is each row's env steps/s over it, measured in the same run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_update import result_header, write_result  # noqa: E402

ROWS = ((1, 1, "flat"), (8, 1, "flat"), (8, 4, "flat"), (8, 4, "conv"))
"""(num_envs, update_frequency, encoder) of each row; the first is the baseline."""


def run(task: str, steps: int, envs: int, every: int, encoder: str) -> dict:
    from otshare.agents.config import DQNConfig
    from otshare.config import TrainConfig
    from otshare.train import train
    from otshare.train.run_dir import read_rows

    config = TrainConfig(tasks=(task,), sharing="none", algo="dqn", total_steps=steps,
                         eval_every=steps // 2, eval_episodes=5, eval_greedy=True,
                         dqn=DQNConfig(num_envs=envs, update_frequency=every,
                                       learning_starts=1000, encoder=encoder))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        train(config, Path(tmp) / "run", progress=False)
        wall = time.perf_counter() - t0
        rows = read_rows(Path(tmp) / "run" / "metrics.csv")
    return {"num_envs": envs, "update_frequency": every, "encoder": encoder, "wall_s": wall,
            "env_steps_per_s": float(rows[-1]["env_steps_per_s"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="MiniGrid-LavaGapS7-v0")
    parser.add_argument("--steps", type=int, default=16_000)
    parser.add_argument("--quick", action="store_true", help="4k steps")
    parser.add_argument("--out", type=Path,
                        default=Path("benchmarks/results/envs_per_task.json"))
    args = parser.parse_args()
    steps = 4_000 if args.quick else args.steps
    results = [run(args.task, steps, *row) for row in ROWS]
    base = results[0]["env_steps_per_s"]
    print(f"{'envs':>4s} {'every':>5s} {'encoder':8s} {'wall s':>7s} {'env steps/s':>11s} ratio")
    for r in results:
        r["ratio"] = r["env_steps_per_s"] / base
        print(f"{r['num_envs']:4d} {r['update_frequency']:5d} {r['encoder']:8s} "
              f"{r['wall_s']:7.1f} {r['env_steps_per_s']:11.0f} {r['ratio']:.2f}")
    write_result(args.out, {**result_header("envs_per_task", "python benchmarks/envs_per_task.py",
                                            args.quick), "task": args.task, "steps": steps,
                            "rows": results})


if __name__ == "__main__":
    main()
