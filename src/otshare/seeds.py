"""Every seed a run derives from its one ``seed``, named and defined here only.

A run has one seed (``TrainConfig.seed``). Everything random in it is seeded from that number by
the functions below, so that two runs with the same seed are identical, two seeds never share a
stream, and the evaluation of a learner never depends on how far training got.

=====================  ==========================================================================
stream                 seed
=====================  ==========================================================================
parameters, sampling   ``seed`` itself: ``jax.random.PRNGKey(seed)`` and ``np.random.default_rng(seed)``
training env of task   ``1000 * seed + i`` (its first reset and its action space); with several
``i``                  envs per task (``num_envs``), env ``e > 0`` of task ``i`` adds ``10**12 * e``
evaluation episode     ``10**6 * (seed + 1) + 1000 * i + e`` (fresh evaluation envs, every time)
``e`` of task ``i``
evaluation actions     ``jax.random.PRNGKey(seed + 7919)`` at every evaluation
a restarted env        ``1000 * seed + i + 7 * agent_step`` (resume of a run whose envs do not
                       replay to their checkpointed state: the envs are made anew and reset
                       with this), plus ``10**12 * e`` for env ``e`` of the task
=====================  ==========================================================================

Task indices stay below 1000 and evaluation episodes below 1000, so the streams do not overlap.

On the fused path (:mod:`otshare.train.fused`) the parameters come from ``PRNGKey(seed)`` split
as above, and everything else from the run key that split leaves: the rooms' resets, the
warm-up and policy actions, the partners, the batches' rows and the rule's draws, one split per
round; evaluation episode ``e`` of task ``i`` from ``fold_in(fold_in(PRNGKey(seed + 7919), i),
e)``, every time.
"""

from __future__ import annotations

__all__ = ["EVAL_KEY_OFFSET", "env_seed", "eval_key_seed", "eval_seed", "restart_seed"]

STREAM_STRIDE = 10**12
"""Env ``e`` of a task (``num_envs > 1``) adds ``STREAM_STRIDE * e`` to env 0's seeds, far from
every other stream (a run's seeds stay below it for seeds under 10**5)."""

TASK_STRIDE = 1000
"""Seeds of one run's tasks are ``TASK_STRIDE * seed + i``."""
EVAL_BASE = 10**6
"""Evaluation episodes are seeded from ``EVAL_BASE * (seed + 1)`` on, far from training seeds."""
EVAL_KEY_OFFSET = 7919
"""The evaluation's action key is ``PRNGKey(seed + EVAL_KEY_OFFSET)`` (a prime, away from seed)."""
RESTART_STRIDE = 7
"""A restarted env's reset seed moves by this per agent step (see the table above)."""


def env_seed(seed: int, task: int, env: int = 0) -> int:
    """The first reset (and action-space seed) of task ``task``'s training env ``env``.

    >>> env_seed(2, 1)
    2001
    >>> env_seed(2, 1, env=3)
    3000000002001
    """
    return TASK_STRIDE * seed + task + STREAM_STRIDE * env


def eval_seed(seed: int, task: int, episode: int) -> int:
    """The reset seed of evaluation episode ``episode`` of task ``task``.

    >>> eval_seed(0, 1, 3)
    1001003
    """
    return EVAL_BASE * (seed + 1) + TASK_STRIDE * task + episode


def eval_key_seed(seed: int) -> int:
    """The seed of the evaluation's ``jax.random.PRNGKey``."""
    return seed + EVAL_KEY_OFFSET


def restart_seed(seed: int, task: int, agent_step: int, env: int = 0) -> int:
    """The reset seed of training env ``env`` of a task, made anew on resume at ``agent_step``
    when the checkpoint's envs do not replay (:func:`otshare.train.checkpoint.replay_envs`)."""
    return env_seed(seed, task, env) + RESTART_STRIDE * agent_step
