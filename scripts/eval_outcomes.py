#!/usr/bin/env python3
"""How a trained run's evaluation episodes end: success, failure, or the time limit, and which
action a policy repeats when it runs out of time (a diagnostic for evaluations of 0).

Usage::

    .venv/bin/python scripts/eval_outcomes.py runs/my-run                    # task 0, greedy
    .venv/bin/python scripts/eval_outcomes.py runs/my-run --task-index 1 --epsilon 0.05
    .venv/bin/python scripts/eval_outcomes.py runs/my-run --attr red_door.is_open

Plays the run's last checkpoint (:func:`otshare.train.policy.load_policy`, greedy actions; with
``--epsilon E`` a uniformly random action instead with probability E) on the run's evaluation
episodes (the environments reset with :func:`otshare.seeds.eval_seed` of the run's seed, as the
trainer's evaluation does) and prints one line per episode: ``success`` (a positive return),
``failure`` (ended with return 0 before the time limit) or ``time-out`` (truncated), its length,
and its most frequent action with its share of the episode. A greedy policy whose episodes time
out on one repeated action is stuck on a no-op or a turn (docs/results/learners-2026-12-24,
"Advantage learning against greedy spins").
``--attr PATH`` (repeatable) adds, per episode, the value of a dotted attribute of the unwrapped
environment when the episode ended, e.g. ``red_door.is_open`` on RedBlueDoors: whether an agent
that timed out had opened the red door.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "src"))


def outcome(total_return: float, truncated: bool) -> str:
    """``success`` for a positive return, else ``time-out`` if truncated, else ``failure``.

    >>> outcome(0.4, True), outcome(0.0, True), outcome(0.0, False)
    ('success', 'time-out', 'failure')
    """
    if total_return > 0:
        return "success"
    return "time-out" if truncated else "failure"


def attribute(env, path: str):
    """The value of the dotted attribute ``path`` of ``env.unwrapped``; ``ValueError`` naming the
    part that is missing."""
    value = env.unwrapped
    for part in path.split("."):
        if not hasattr(value, part):
            raise ValueError(f"the environment has no attribute {path!r} ({part!r} is missing)")
        value = getattr(value, part)
    return value


def play(policy, env, seed: int, epsilon: float, rng) -> tuple[float, bool, list[int]]:
    """One episode from ``env.reset(seed=seed)``: (return, truncated, actions)."""
    obs, _ = env.reset(seed=seed)
    total, actions = 0.0, []
    while True:
        action = (int(rng.integers(env.action_space.n)) if rng.random() < epsilon
                  else int(policy(obs)))
        actions.append(action)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        if terminated or truncated:
            return total, bool(truncated), actions


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--task-index", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes to play (default: the run's eval_episodes)")
    parser.add_argument("--epsilon", type=float, default=0.0,
                        help="probability of a uniformly random action (default 0: greedy)")
    parser.add_argument("--attr", action="append", default=[], metavar="PATH",
                        help="dotted attribute of the unwrapped env to print at each episode's "
                             "end, e.g. red_door.is_open (repeatable)")
    args = parser.parse_args(argv)
    if not 0.0 <= args.epsilon <= 1.0:
        parser.error(f"--epsilon must be in [0, 1], got {args.epsilon}")

    import numpy as np

    from otshare.seeds import eval_seed
    from otshare.train.policy import load_policy
    from otshare.train.run_dir import RunPaths, read_run_config
    from otshare.train.tasks import make_task_env

    try:
        policy = load_policy(args.run_dir, args.task_index, greedy=True)
        config = read_run_config(RunPaths(args.run_dir))
    except (FileNotFoundError, ValueError) as err:
        print(f"eval_outcomes.py: {err}", file=sys.stderr)
        return 2
    task = config.tasks[args.task_index]
    env = make_task_env(config.task_specs[args.task_index])  # as the trainer's evaluation
    rng = np.random.default_rng(0)
    episodes = config.eval_episodes if args.episodes is None else args.episodes
    counts = collections.Counter()
    env.reset(seed=eval_seed(config.seed, args.task_index, 0))
    try:  # a wrong --attr is refused before any episode is played
        for path in args.attr:
            attribute(env, path)
    except ValueError as err:
        print(f"eval_outcomes.py: {err}", file=sys.stderr)
        return 2
    for e in range(episodes):
        total, truncated, actions = play(policy, env, eval_seed(config.seed, args.task_index, e),
                                         args.epsilon, rng)
        kind = outcome(total, truncated)
        counts[kind] += 1
        action, n = collections.Counter(actions).most_common(1)[0]
        extra = "".join(f", {p} {attribute(env, p)}" for p in args.attr)
        print(f"episode {e}: {kind:8s} return {total:.3f}  {len(actions)} steps, most often "
              f"action {action} ({n / len(actions):.0%}){extra}")
    env.close()
    print(f"{task}: " + ", ".join(f"{counts[k]} {k}" for k in ("success", "failure", "time-out")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
