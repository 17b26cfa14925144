"""Reward labels of shared transitions: a stage between sampling another task's batch and the update.

``--share-reward`` says what reward and termination a receiving task learns from on a transition
another task collected:

* ``source``: the other task's own reward and termination (thesis Algorithm 6; the default);
* ``zero``: reward 0, the other task's termination kept (UDS, Yu et al. ICML 2022: unlabeled
  data gets the lowest reward; MiniGrid's lowest is 0);
* ``relabel``: reward and termination recomputed with the *receiving* task's reward function.

A task can relabel if its environment (or a wrapper of it) offers the small protocol
:class:`Relabelable`: ``relabel_keys``, the ``info`` entries its reward function reads, present in
the ``info`` of ``reset`` and of every ``step``, and ``reward_for(info_next)``, which maps those
entries of a batch of steps to ``(reward, terminated)``. The trainer stores those entries with
every transition (flattened, the buffer's ``info`` field) and calls the receiver's ``reward_for``
on the shared batch. The OTShare rooms offer it (``docs/envs.md``); a task without it gives a
clear error naming the task.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Literal, NamedTuple, Protocol

import numpy as np

from otshare.errors import UserError

__all__ = ["LABELS", "REWARD_LABELS", "Relabel", "Relabelable", "ShareReward", "label_shared", "relabel_spec",
           "record_info"]

ShareReward = Literal["source", "zero", "relabel"]
REWARD_LABELS: tuple[str, ...] = ("source", "zero", "relabel")
LABELS = REWARD_LABELS  # the name before 0.2


class Relabelable(Protocol):
    """What a task offers to have other tasks' transitions relabelled with its reward."""

    relabel_keys: tuple[str, ...]

    def reward_for(self, info_next: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(reward, terminated)`` of steps whose ``info`` entries are ``info_next[key]``, arrays
        of shape ``batch + shape_of_the_entry``; both outputs have shape ``batch``."""


class Relabel(NamedTuple):
    """How a run relabels: the recorded keys, their flattened sizes, each task's reward function."""

    keys: tuple[str, ...]
    sizes: tuple[int, ...]
    reward_fns: tuple[Callable[[Mapping[str, np.ndarray]], tuple[np.ndarray, np.ndarray]], ...]

    @property
    def width(self) -> int:
        """Floats stored per transition."""
        return int(sum(self.sizes))


def _attr(env, name: str):
    try:
        return env.get_wrapper_attr(name)
    except AttributeError:
        return None


def relabel_spec(envs: Sequence, labels: Sequence[str], reset_infos: Sequence[dict]) -> Relabel:
    """Check that every task can relabel, with the same recorded keys, and build the
    :class:`Relabel` of the run; ``ValueError`` naming the first task that cannot."""
    keys, sizes, fns = None, None, []
    for env, label, info in zip(envs, labels, reset_infos):
        task_keys, fn = _attr(env, "relabel_keys"), _attr(env, "reward_for")
        if task_keys is None or fn is None:
            raise UserError(
                f"task {label!r} has no reward function for relabelling (an env attribute "
                "relabel_keys and a method reward_for(info_next), docs/train.md); use "
                "--share-reward source or zero"
            )
        task_keys = tuple(task_keys)
        missing = [k for k in task_keys if k not in info]
        if missing:
            raise UserError(f"task {label!r} lists relabel_keys {missing} that its reset info "
                             "does not hold")
        task_sizes = tuple(int(np.size(info[k])) for k in task_keys)
        if keys is None:
            keys, sizes = task_keys, task_sizes
        elif (task_keys, task_sizes) != (keys, sizes):
            raise UserError(
                f"tasks {labels[0]!r} and {label!r} record different relabel fields "
                f"({keys} vs {task_keys}); relabelling needs the same fields in every task"
            )
        fns.append(fn)
    return Relabel(keys or (), sizes or (), tuple(fns))


def record_info(info: Mapping, relabel: Relabel) -> np.ndarray:
    """The flattened float32 record of a step's ``info`` that the buffer stores, shape (width,)."""
    if not relabel.keys:
        return np.zeros(0, np.float32)
    return np.concatenate([np.ravel(np.asarray(info[k], np.float32)) for k in relabel.keys])


def _unpack(records: np.ndarray, relabel: Relabel) -> dict[str, np.ndarray]:
    out, start = {}, 0
    for key, size in zip(relabel.keys, relabel.sizes):
        part = records[..., start:start + size]
        out[key] = part[..., 0] if size == 1 else part
        start += size
    return out


def label_shared(
    mode: str,
    reward: np.ndarray,
    terminated: np.ndarray,
    info: np.ndarray,
    receivers: np.ndarray,
    relabel: Relabel | None = None,
    steps: np.ndarray | None = None,
    gamma: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The reward and termination the receivers learn from on shared transitions.

    An n-step row (``info`` with ``n`` records of the relabel width, one per step summed,
    :mod:`otshare.train.buffer`) is relabelled step by step: with the receiver's ``(r_j, d_j)``
    for its ``steps`` records, the reward is ``sum_{j <= J} gamma^j r_j`` and the row is
    terminal iff some ``d_j`` is, ``J`` being the first such step (else the last): a return cut
    where the receiver's episode would end. Where it is not cut, the row's stored ``next_obs``
    and ``steps`` give the bootstrap, as for the source task.

    Parameters
    ----------
    mode : {"source", "zero", "relabel"}
    reward, terminated : arrays, shape (m, B)
        As the other tasks stored them.
    info : float32 array, shape (m, B, width)
        The stored records (:func:`record_info`); read by ``relabel`` only.
    receivers : int array, shape (m,)
        The receiving task of each row.
    relabel : Relabel
        Needed for ``relabel``.
    steps : int array, shape (m, B)
        Rewards summed per row; needed for ``relabel`` of n-step rows.
    gamma : float or None
        The discount of the n-step returns; needed with ``steps`` (None: one-step rows).

    Returns
    -------
    reward, terminated : arrays, shape (m, B)
        ``source`` returns the inputs themselves; the other labels float32 arrays.

    >>> r, d = np.ones((2, 3)), np.zeros((2, 3))
    >>> label_shared("zero", r, d, np.zeros((2, 3, 0)), np.array([0, 1]))[0].tolist()
    [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    """
    if mode == "source":
        return reward, terminated
    reward = np.asarray(reward, np.float32)
    terminated = np.asarray(terminated, np.float32)
    if mode == "zero":
        return np.zeros_like(reward), terminated
    if mode != "relabel":
        raise UserError(f"share_reward must be one of {', '.join(REWARD_LABELS)}; got {mode!r}")
    if relabel is None:
        raise UserError("share_reward='relabel' needs the run's Relabel (relabel_spec)")
    slots = info.shape[-1] // relabel.width if relabel.width else 1
    if slots > 1 and (steps is None or gamma is None):
        raise ValueError("n-step rows (info of several records) need their steps and discount "
                         "to relabel")
    records = info.reshape(info.shape[:-1] + (slots, relabel.width))
    new_r, new_d = np.empty_like(reward), np.empty_like(terminated)
    for task in np.unique(receivers):
        rows = receivers == task
        r, d = relabel.reward_fns[int(task)](_unpack(records[rows], relabel))
        shape = new_r[rows].shape + (slots,)
        r = np.broadcast_to(np.asarray(r, np.float32), shape)
        d = np.broadcast_to(np.asarray(d, np.float32), shape)
        if slots == 1:
            new_r[rows], new_d[rows] = r[..., 0], d[..., 0]
        else:
            new_r[rows], new_d[rows] = _n_step_return(r, d, np.asarray(steps)[rows], gamma)
    return new_r, new_d


def _n_step_return(r: np.ndarray, d: np.ndarray, steps: np.ndarray,
                   gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """``(return, terminated)`` of rows with per-step rewards and ends ``r, d`` (shape
    ``batch + (n,)``) of which the first ``steps`` are real: the sum is cut after the first end.
    The terms are added in the buffer's order and precision (``float32(gamma**j) * r_j``), so
    a task's own reward function gives back its stored return bit for bit."""
    ret = np.zeros(r.shape[:-1], np.float32)
    live = np.ones(r.shape[:-1], bool)  # no end before step j, and step j is real
    ended = np.zeros(r.shape[:-1], bool)
    for j in range(r.shape[-1]):
        live &= j < steps
        ret = np.where(live, ret + np.float32(gamma**j) * r[..., j], ret)
        step_ends = live & (d[..., j] != 0)
        ended |= step_ends
        live &= ~step_ends
    return ret.astype(np.float32), ended.astype(np.float32)
