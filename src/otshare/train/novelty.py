"""A count-based exploration bonus for replay learners (Tang et al. 2017, "#Exploration: A Study
of Count-Based Exploration for Deep Reinforcement Learning"; Strehl & Littman 2008 for the
``beta / sqrt(N)`` form).

Each stored transition's reward becomes ``r + beta / sqrt(N(s'))``, with ``N(s')`` the number of
times the task's training envs have reached an observation equal to ``s'`` (this step included).
Observations are counted by an exact hash into a table of ``2 ** TABLE_BITS`` buckets per task
(Tang et al. count SimHash codes of learned or pixel features; MiniGrid's 7x7x3 views are small
and discrete, so equal views are counted together and different ones apart, up to the table's
collisions). The counts are part of the run's state (its checkpoint), one table per task shared
by its ``num_envs`` envs.

Only the stored reward carries the bonus: the episode returns the trainer records and every
evaluation see the environment's reward alone. A shared batch carries its *source* task's
bonus under the ``source`` reward label (``zero`` and ``relabel`` replace it with the
receiver's reward, as they replace the source's reward).

Why written here: the hash-count bonus is a few lines of NumPy on the trainer's host side (where
observations are); the exploration libraries that ship one (e.g. rllte, rlmeta) wrap whole
training loops in PyTorch.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TABLE_BITS", "count_bonus", "new_counts", "observation_hash"]

TABLE_BITS = 20
"""log2 of the buckets per task (1M; 4 MiB of int32 counts per task)."""

_MIX = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing's multiplier (Knuth)


def _weights(width: int) -> np.ndarray:
    """Fixed odd 64-bit multipliers, one per byte of an observation (the same in every run, so
    the run's random streams are untouched)."""
    rng = np.random.default_rng(0x0751A2E)
    return rng.integers(0, 2**63, size=width, dtype=np.uint64) * np.uint64(2) + np.uint64(1)


def observation_hash(obs: np.ndarray, bits: int = TABLE_BITS) -> np.ndarray:
    """Bucket index in ``[0, 2 ** bits)`` of each observation of ``obs`` (leading axis: one per
    observation, any dtype); equal observations get equal buckets.

    >>> a = np.zeros((3, 2, 2), np.uint8); a[1, 0, 0] = 5
    >>> h = observation_hash(a, bits=8)
    >>> bool(h[0] == h[2]), bool(h[0] != h[1]), bool((h < 256).all())
    (True, True, True)
    """
    flat = np.ascontiguousarray(obs).reshape(obs.shape[0], -1).view(np.uint8)
    with np.errstate(over="ignore"):  # wrapping multiplication is the hash
        mixed = (flat.astype(np.uint64) * _weights(flat.shape[1])).sum(axis=1, dtype=np.uint64)
        mixed = (mixed ^ (mixed >> np.uint64(29))) * _MIX
    return (mixed >> np.uint64(64 - bits)).astype(np.int64)


def new_counts(n_tasks: int, bits: int = TABLE_BITS) -> np.ndarray:
    """Nothing visited yet: (n_tasks, 2 ** bits) zeros."""
    return np.zeros((n_tasks, 2**bits), np.int32)


def count_bonus(counts: np.ndarray, next_obs: np.ndarray, streams: int,
                scale: float) -> np.ndarray:
    """Count the observations ``next_obs`` (one per env; the envs of task ``t`` at ``t * streams``
    onwards, as the trainer orders them) in ``counts`` (n_tasks, buckets; updated in place) and
    return each env's bonus ``scale / sqrt(N)`` (float32), ``N`` counting this round's visits.

    >>> c = new_counts(1, bits=8)
    >>> obs = np.zeros((2, 1), np.uint8)  # two envs of one task reach the same view
    >>> [round(float(b), 4) for b in count_bonus(c, obs, streams=2, scale=1.0)]
    [0.7071, 0.7071]
    >>> [round(float(b), 4) for b in count_bonus(c, obs[:1] + 1, streams=1, scale=1.0)]
    [1.0]
    """
    buckets = observation_hash(next_obs, int(np.log2(counts.shape[1])))
    task = np.arange(next_obs.shape[0]) // streams
    np.add.at(counts, (task, buckets), 1)
    return (np.float32(scale) / np.sqrt(counts[task, buckets].astype(np.float32))).astype(
        np.float32)
