"""Evaluate a saved policy (``otshare evaluate RUN``): returns and success per task, and, if asked,
the frames of an episode as a GIF.

It loads each task's trained agent with :func:`otshare.train.load_policy` (the last checkpoint of
a replay learner's run, each task's saved state for a rollout learner's) and plays
``episodes`` episodes of that task on fresh environments seeded as the trainer's evaluation is
(:func:`otshare.seeds.eval_seed`), so ``--episodes`` equal to the run's ``eval_episodes`` on a
finished run plays the episodes its last evaluation played (the actions are drawn with another
key, so sampled returns may differ; ``--greedy`` returns do not).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from otshare.errors import UserError
from otshare.seeds import eval_seed
from otshare.train.evaluation import play_episode
from otshare.train.run_dir import RunPaths, read_run_config

__all__ = ["TaskScore", "evaluate_run", "write_gif"]


@dataclass(frozen=True)
class TaskScore:
    """One task's evaluation: mean return and success (NaN where undefined) over ``episodes``."""

    task: str
    task_index: int
    episodes: int
    mean_return: float
    std_return: float
    success: float
    gif: Path | None = None


def _task_indices(tasks: tuple[str, ...], task: str | None) -> list[int]:
    if task is None:
        return list(range(len(tasks)))
    if task.isdigit() and int(task) < len(tasks):
        return [int(task)]
    hits = [i for i, t in enumerate(tasks) if t == task]
    if not hits:
        listed = "; ".join(f"{i}: {t}" for i, t in enumerate(tasks))
        raise UserError(f"--task {task!r} is not a task of this run; give its index or its "
                         f"name as written in the run ({listed})")
    return hits[:1]


def write_gif(frames: list[np.ndarray], path: Path, fps: int = 6) -> Path:
    """Frames (H, W, 3 uint8) as an animated GIF (Pillow, which matplotlib brings)."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(f, np.uint8)) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0)
    return path


def evaluate_run(run: Path, task: str | None = None, episodes: int = 10, greedy: bool = False,
                 render: Path | None = None, seed: int = 0,
                 allow_pickle: bool = False) -> list[TaskScore]:
    """Play ``episodes`` episodes of each task (or of ``task``: its index or name) with the run's
    trained agents; with ``render``, the first episode of each task is written as
    ``render/task<i>.gif``. ``ValueError`` / ``FileNotFoundError`` naming what is missing. The
    pickled files of a folder written by an earlier otshare are read only with
    ``allow_pickle`` (:func:`otshare.train.policy.load_learner_state`)."""
    from otshare.envs import make_env
    from otshare.train.platform import check_platform
    from otshare.train.policy import load_policy

    if episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {episodes}")
    check_platform()
    paths = RunPaths(Path(run))
    config = read_run_config(paths)
    if render is not None and render.exists() and not render.is_dir():
        raise UserError(f"--render {render} is a file; give a folder for the GIFs")
    scores = []
    for i in _task_indices(config.tasks, task):
        spec = config.task_specs[i]
        policy = load_policy(paths.root, i, greedy=greedy, seed=seed, allow_pickle=allow_pickle)
        kwargs = dict(spec.kwargs)
        env = make_env(spec.env_id, **({"render_mode": "rgb_array"} | kwargs if render else kwargs))
        frames: list = []
        played = [play_episode(env, policy, eval_seed(config.seed, i, e),
                               frames if render is not None and e == 0 else None)
                  for e in range(episodes)]
        returns, successes = zip(*played)
        env.close()
        gif = write_gif(frames, Path(render) / f"task{i}.gif") if render is not None else None
        scores.append(TaskScore(spec.label, i, episodes, float(np.mean(returns)),
                                float(np.std(returns)), float(np.mean(successes)), gif))
    return scores
