"""Replay buffers of all tasks in one set of preallocated NumPy arrays.

Rounds are synchronous (every task adds one transition per round, thesis Algorithm 6; with
``num_envs`` environments per task, one per env), so the
buffers of the ``n`` tasks are stored as arrays with a leading task axis and filled together. One
fancy-indexing gather then samples the batches of every task at once, which keeps host work per
round small (see ``benchmarks/NOTES.md``).

With n-step returns (``add(..., n_step=n)``) a row is written as a one-step transition and then
*extended in place* by the next ``n - 1`` steps of the same episode: its reward becomes
``sum_j gamma^j r_{t+j}``, its ``next_obs`` and ``terminated`` those of the latest step, and
``steps`` the number ``m`` of rewards summed (the target bootstraps with ``gamma ** m``). An
episode end (termination or truncation) stops the extension, so a return never crosses episodes
and a truncated one still bootstraps from the true last observation. The newest ``n - 1`` rows of
an open episode hold shorter returns until the following steps arrive; sampling them gives a
valid ``m``-step target with ``m < n``.

A run that relabels shared rows with n-step returns keeps every step's relabel record: the
``info`` field then has ``n`` slots of the record's width, slot ``j`` holding the record of step
``t + j`` (zeros past ``steps``), so that a receiver's reward function can recompute the whole
return (:func:`otshare.sharing.labels.label_shared`).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from otshare.errors import UserError

__all__ = ["Transitions", "ReplayBuffers", "check_fits", "init_buffers", "add", "sample", "sample_field"]


class Transitions(NamedTuple):
    """Transitions with leading axes (tasks, ...) as stored or sampled.

    ``position`` is the agent's cell (x, y) before the step, kept for position-based distances.
    ``info`` is the step's record of the ``info`` entries a receiving task's reward function reads
    to relabel the transition (:func:`otshare.sharing.labels.record_info`); width 0 unless the
    run relabels, and in a buffer of n-step rows ``n`` such records, one per step summed.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    position: np.ndarray
    info: np.ndarray
    steps: np.ndarray | None = None
    """Rewards summed in ``reward`` (1 unless n-step returns); filled in by :func:`add`."""


class ReplayBuffers(NamedTuple):
    """Ring buffers of ``n_tasks`` tasks; ``size`` and ``cursor`` are shared (synchronous adds).

    ``open`` counts, per env (``n_tasks * num_envs``), the rows of that env just before the cursor
    whose n-step return the next step still extends (0 after an episode end; at most
    ``n_step - 1``).
    """

    data: Transitions  # arrays of shape (n_tasks, capacity, ...)
    size: int
    cursor: int
    open: np.ndarray | None = None

    @property
    def capacity(self) -> int:
        return int(self.data.action.shape[1])


def buffer_bytes(n_tasks: int, capacity: int, obs_shape: tuple[int, ...], obs_dtype: np.dtype,
                 info_width: int = 0) -> int:
    """Bytes the buffers of :func:`init_buffers` hold: per transition two observations, the
    action, reward, terminated flag and step count (4 bytes each), the position (8) and the
    relabel info (4 per value)."""
    obs = int(np.prod(obs_shape, dtype=np.int64)) * np.dtype(obs_dtype).itemsize
    return n_tasks * capacity * (2 * obs + 4 * 4 + 8 + 4 * info_width)


def machine_memory() -> int | None:
    """This machine's physical memory in bytes (None where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def check_fits(n_tasks: int, capacity: int, obs_shape: tuple[int, ...], obs_dtype: np.dtype,
               info_width: int = 0, copies: int = 1) -> None:
    """``UserError`` if ``copies`` sets of the buffers of :func:`init_buffers` (one per seed
    of a program) would need more memory than the machine has, or the capacity is below 1."""
    if capacity < 1:
        raise UserError(f"buffer capacity must be >= 1, got {capacity}")
    need = copies * buffer_bytes(n_tasks, capacity, obs_shape, obs_dtype, info_width)
    have = machine_memory()
    if have is not None and need > have:
        runs = f" for each of {copies} seeds" if copies > 1 else ""
        raise UserError(
            f"replay buffers of {capacity} transitions for each of {n_tasks} tasks{runs} would "
            f"need {need / 2**30:.1f} GiB, more than this machine's {have / 2**30:.1f} GiB; "
            "lower the buffer size (e.g. --sac.buffer-size)")


def init_buffers(
    n_tasks: int, capacity: int, obs_shape: tuple[int, ...], obs_dtype: np.dtype,
    info_width: int = 0, streams: int = 1,
) -> ReplayBuffers:
    """Empty buffers; observations keep their own dtype (uint8 MiniGrid images stay 1 byte);
    ``info_width`` float32 values of relabel info per transition. ``ValueError`` if they would
    need more memory than the machine has (checked before anything is allocated)."""
    check_fits(n_tasks, capacity, obs_shape, obs_dtype, info_width)
    shape = (n_tasks, capacity)
    data = Transitions(
        obs=np.zeros(shape + tuple(obs_shape), obs_dtype),
        action=np.zeros(shape, np.int32),
        reward=np.zeros(shape, np.float32),
        next_obs=np.zeros(shape + tuple(obs_shape), obs_dtype),
        terminated=np.zeros(shape, np.float32),
        position=np.zeros(shape + (2,), np.float32),
        info=np.zeros(shape + (info_width,), np.float32),
        steps=np.ones(shape, np.int32),
    )
    return ReplayBuffers(data, 0, 0, np.zeros(n_tasks * streams, np.int64))


def add(buffers: ReplayBuffers, step: Transitions, ended: np.ndarray | None = None,
        n_step: int = 1, gamma: float = 1.0, streams: int = 1) -> ReplayBuffers:
    """Store one transition per env (arrays with leading axis ``n_tasks * streams``, the envs of
    task ``t`` at ``t * streams ... t * streams + streams - 1``); overwrites the oldest.

    The ``streams`` envs of a task write ``streams`` consecutive rows of its buffer each round,
    so env ``e``'s row of ``j`` rounds ago is ``streams * j`` rows before its new one.
    ``step.steps`` is ignored (a new row holds one step). With ``n_step > 1``, ``ended``
    (one flag per env) says which envs' episodes ended with this step, and the step also extends
    the returns of the open rows of the same env before it (see the module docstring).
    ``step.info`` holds one record per env; a buffer whose ``info`` is ``n_step`` times wider
    keeps it in the slot of its step (slot 0 of the new row, slot ``j`` of the row ``j`` steps
    before).
    """
    c, cap = buffers.cursor, buffers.capacity
    n = step.action.shape[0] // streams
    rows = (c + np.arange(streams)) % cap
    width = step.info.shape[-1]
    slotted = n_step > 1 and width > 0 and buffers.data.info.shape[-1] == n_step * width
    for name, field, value in zip(Transitions._fields, buffers.data, step):
        if name == "info" and slotted:
            value = np.concatenate([value, np.zeros((value.shape[0], (n_step - 1) * width),
                                                    value.dtype)], axis=1)
        if name != "steps":
            field[:, rows] = value.reshape((n, streams) + value.shape[1:])
    d = buffers.data
    d.steps[:, rows] = 1
    opened = buffers.open
    if n_step > 1:
        for j in range(1, n_step):
            env = np.nonzero(opened >= j)[0]  # flat env index: task * streams + e
            if env.size == 0:
                break
            task, row = env // streams, (c + env % streams - streams * j) % cap
            d.reward[task, row] += np.float32(gamma**j) * step.reward[env]
            d.next_obs[task, row] = step.next_obs[env]
            d.terminated[task, row] = step.terminated[env]
            d.steps[task, row] = j + 1
            if slotted:
                d.info[task, row, j * width:(j + 1) * width] = step.info[env]
        opened = np.where(np.asarray(ended, bool), 0, np.minimum(opened + 1, n_step - 1))
    return ReplayBuffers(d, min(buffers.size + streams, cap), (c + streams) % cap, opened)


def _indices(
    buffers: ReplayBuffers, n_batches: int, batch_size: int, rng: np.random.Generator
) -> np.ndarray:
    if buffers.size == 0:
        raise UserError("cannot sample from empty buffers: add transitions first")
    return rng.integers(0, buffers.size, size=(n_batches, batch_size))


def sample(
    buffers: ReplayBuffers, tasks: np.ndarray, batch_size: int, rng: np.random.Generator
) -> Transitions:
    """One batch from the buffer of each entry of ``tasks``: arrays of shape (len(tasks), B, ...).

    Indices are drawn uniformly with replacement from the filled part, independently per entry.
    """
    tasks = np.asarray(tasks)
    idx = _indices(buffers, tasks.shape[0], batch_size, rng)
    rows = tasks[:, None]
    return Transitions(*(field[rows, idx] for field in buffers.data))


def sample_field(
    buffers: ReplayBuffers, name: str, tasks: np.ndarray, batch_size: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Like :func:`sample`, but gathers only the field ``name`` (e.g. ``"obs"``).

    For batches that are only measured (the sharing rule's second own batch): gathering the
    other five fields would be wasted work on every round.
    """
    tasks = np.asarray(tasks)
    idx = _indices(buffers, tasks.shape[0], batch_size, rng)
    return getattr(buffers.data, name)[tasks[:, None], idx]
