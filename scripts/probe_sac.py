"""Look inside a SAC run's last checkpoint: per state of one evaluation episode, both critics'
Q-values for every action, the policy's probabilities and the temperature.

    python scripts/probe_sac.py RUN_DIR TASK_INDEX [--steps 12] [--episode 0]

The episode starts from the run's own evaluation seed for that episode and follows the policy's
most probable action (as a greedy evaluation does), or with ``--follow q`` the action with the
highest min(Q1, Q2); so it shows what the critics prefer where the policy goes wrong
(docs/results/learners-2026-12-24: why the rooms' SAC collapses).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path)
    p.add_argument("task", type=int)
    p.add_argument("--steps", type=int, default=12)
    p.add_argument("--episode", type=int, default=0)
    p.add_argument("--follow", choices=("policy", "q"), default="policy")
    args = p.parse_args(argv)

    import jax.numpy as jnp
    import numpy as np

    from otshare.agents import sac
    from otshare.envs import make_env
    from otshare.seeds import eval_seed
    from otshare.train.policy import load_learner_state

    cfg, state = load_learner_state(args.run, args.task)
    if cfg.algo != "sac":
        raise SystemExit(f"error: {args.run} is a {cfg.algo} run; this probe reads SAC critics")
    print(f"alpha {float(jnp.exp(state.log_alpha)):.4f}, updates {int(state.step)}, "
          f"gamma {cfg.sac.gamma}")
    spec = cfg.task_specs[args.task]
    env = make_env(spec.env_id, **dict(spec.kwargs))
    obs, _ = env.reset(seed=eval_seed(cfg.seed, args.task, args.episode))
    for t in range(args.steps):
        x = jnp.asarray(obs)[None]
        probs, _ = sac.policy(state, x)
        q1, q2 = (np.asarray(q)[0] for q in sac.q_values(state, x))
        pi = np.asarray(probs)[0]
        a = int(np.argmax(pi if args.follow == "policy" else np.minimum(q1, q2)))
        print(f"{t:3d} Q1 {q1.round(4)} Q2 {q2.round(4)} pi {pi.round(3)} "
              f"-> action {a}")
        obs, r, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            print(f"episode ends, reward {r:.3f}")
            break


if __name__ == "__main__":
    main()
