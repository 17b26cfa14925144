"""Replay buffers of all tasks as JAX arrays, for a training round compiled into ``lax.scan``.

The device twin of :mod:`otshare.train.buffer` for one environment per task: :func:`add_device`
gives exactly the rows, ``size``, ``cursor`` and ``open`` that :func:`otshare.train.buffer.add`
(``streams=1``) gives for the same steps, including the n-step rows extended in place (see that
module's docstring), and the samplers gather the same rows for the same indices. The state is a
pytree of fixed-shape arrays with no Python control flow on traced values, so a whole window of
rounds can be one jitted ``scan``, and ``jax.vmap`` over a leading seed axis runs independent
buffers side by side. :func:`to_host` and :func:`from_host` convert to and from the NumPy buffers
(checkpoints keep that format).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from otshare.errors import UserError
from otshare.train.buffer import ReplayBuffers, Transitions, init_buffers

__all__ = [
    "DeviceBuffers", "add_device", "from_host", "gather_rows", "init_device_buffers",
    "sample_device", "sample_device_field", "to_host",
]


class DeviceBuffers(NamedTuple):
    """Ring buffers of ``n_tasks`` tasks on the device; ``size`` and ``cursor`` are shared.

    ``open`` counts, per task, the rows just before the cursor whose n-step return the next step
    still extends, as :attr:`otshare.train.buffer.ReplayBuffers.open`.
    """

    data: Transitions  # jax arrays of shape (n_tasks, capacity, ...); steps int32
    size: jax.Array  # () int32, rows filled
    cursor: jax.Array  # () int32, next row to write
    open: jax.Array  # (n_tasks,) int32

    @property
    def capacity(self) -> int:
        return int(self.data.action.shape[-1])


def init_device_buffers(
    n_tasks: int, capacity: int, obs_shape: tuple[int, ...], obs_dtype=jnp.uint8,
) -> DeviceBuffers:
    """:func:`otshare.train.buffer.init_buffers` (its dtypes, its checks) on the device, with no
    relabel info (``info`` has width 0)."""
    return from_host(init_buffers(n_tasks, capacity, tuple(obs_shape), np.dtype(obs_dtype)))


def _set_column(field: jax.Array, row: jax.Array, value: jax.Array) -> jax.Array:
    """``field`` with row ``row`` of every task replaced by ``value`` (cast to its dtype)."""
    return field.at[:, row].set(jnp.asarray(value).astype(field.dtype))


def _write_row(data: Transitions, step: Transitions, row: jax.Array) -> Transitions:
    """``data`` with the new one-step transitions of ``step`` at ``row`` (``steps`` = 1)."""
    new = {}
    for name, field in zip(Transitions._fields, data):
        value = getattr(step, name)
        if name == "steps":
            value = jnp.ones(field.shape[:1], field.dtype)
        elif value is None:  # no relabel info given: the row holds none
            value = jnp.zeros(field.shape[:1] + field.shape[2:], field.dtype)
        new[name] = _set_column(field, row, value)
    return Transitions(**new)


def _rounded_product(factor: float, values: jax.Array, zero: jax.Array) -> jax.Array:
    """``float32(factor) * values`` rounded to float32 on its own, before any add it feeds.

    XLA fuses a multiply that feeds an add into one FMA (a single rounding), where NumPy rounds
    the product and the sum separately. Passing the product's bits through an integer ``xor``
    with ``zero`` (an int32 that is 0 at run time but unknown to the compiler) keeps the two
    roundings apart, so the sums equal NumPy's bit for bit.
    """
    product = jnp.float32(factor) * values.astype(jnp.float32)
    bits = jax.lax.bitcast_convert_type(product, jnp.int32) ^ zero
    return jax.lax.bitcast_convert_type(bits, jnp.float32)


def _extend_row(data: Transitions, step: Transitions, row: jax.Array, live: jax.Array, j: int,
                gamma: float, zero: jax.Array) -> Transitions:
    """``data`` with row ``row`` of the tasks where ``live`` extended by ``step`` as its
    ``j``-th later step: discounted reward added, ``next_obs`` and ``terminated`` replaced.
    ``zero`` is as for :func:`_rounded_product`."""

    def keep_or(field: jax.Array, value: jax.Array) -> jax.Array:
        old = field[:, row]
        mask = live.reshape(live.shape + (1,) * (old.ndim - 1))
        return _set_column(field, row, jnp.where(mask, value.astype(field.dtype), old))

    reward = data.reward[:, row] + _rounded_product(gamma**j, step.reward, zero)
    return data._replace(
        reward=keep_or(data.reward, reward),
        next_obs=keep_or(data.next_obs, jnp.asarray(step.next_obs)),
        terminated=keep_or(data.terminated, jnp.asarray(step.terminated)),
        steps=keep_or(data.steps, jnp.full(data.steps.shape[:1], j + 1, jnp.int32)),
    )


def add_device(buffers: DeviceBuffers, step: Transitions, ended: jax.Array | None = None,
               n_step: int = 1, gamma: float = 1.0) -> DeviceBuffers:
    """Store one transition per task (arrays with leading axis ``n_tasks``), overwriting the
    oldest; the same result as :func:`otshare.train.buffer.add` with ``streams=1``.

    ``step.steps`` is ignored and ``step.info`` may be None. With ``n_step > 1``, ``ended``
    ((n_tasks,) bool) says which tasks' episodes ended (terminated or truncated) with this step,
    and the step also extends the open rows before the cursor. ``n_step`` and ``gamma`` are
    Python constants (static under ``jax.jit``); rewards are summed in float32. With
    ``n_step = 1``, ``open`` is left as it is (as NumPy leaves it).
    """
    cap = buffers.capacity
    cursor = buffers.cursor
    data = _write_row(buffers.data, step, cursor)
    opened = buffers.open
    if n_step > 1:
        zero = buffers.size >> 31  # 0: size is never negative
        for j in range(1, n_step):
            data = _extend_row(data, step, (cursor - j) % cap, opened >= j, j, gamma, zero)
        opened = jnp.where(jnp.asarray(ended, bool), 0, jnp.minimum(opened + 1, n_step - 1))
        opened = opened.astype(jnp.int32)
    size = jnp.minimum(buffers.size + 1, cap).astype(jnp.int32)
    return DeviceBuffers(data, size, ((cursor + 1) % cap).astype(jnp.int32), opened)


def gather_rows(buffers: DeviceBuffers, tasks: jax.Array, idx: jax.Array) -> Transitions:
    """Rows ``idx`` ((m, B)) of the buffers of ``tasks`` ((m,)): arrays of shape (m, B, ...)."""
    rows = jnp.asarray(tasks)[:, None]
    return Transitions(*(field[rows, idx] for field in buffers.data))


def _indices(buffers: DeviceBuffers, n_batches: int, batch_size: int, key: jax.Array) -> jax.Array:
    """Indices (n_batches, batch_size) uniform with replacement over the filled rows.

    Empty buffers cannot be refused under ``jit``: they give index 0 (a row of zeros).
    """
    return jax.random.randint(key, (n_batches, batch_size), 0, buffers.size)


def sample_device(
    buffers: DeviceBuffers, tasks: jax.Array, batch_size: int, key: jax.Array
) -> Transitions:
    """One batch from the buffer of each entry of ``tasks``: arrays of shape (len(tasks), B, ...).

    Indices are drawn uniformly with replacement from the filled part, independently per entry.
    """
    tasks = jnp.asarray(tasks)
    return gather_rows(buffers, tasks, _indices(buffers, tasks.shape[0], batch_size, key))


def sample_device_field(
    buffers: DeviceBuffers, name: str, tasks: jax.Array, batch_size: int, key: jax.Array
) -> jax.Array:
    """Like :func:`sample_device`, but gathers only the field ``name``; the same ``key`` gives
    the same rows."""
    tasks = jnp.asarray(tasks)
    idx = _indices(buffers, tasks.shape[0], batch_size, key)
    return getattr(buffers.data, name)[tasks[:, None], idx]


def to_host(buffers: DeviceBuffers) -> ReplayBuffers:
    """A NumPy copy (writable arrays, ``open`` as int64), e.g. for a checkpoint."""
    data = Transitions(*(np.array(field) for field in buffers.data))
    return ReplayBuffers(data, int(buffers.size), int(buffers.cursor),
                         np.array(buffers.open, np.int64))


def from_host(buffers: ReplayBuffers) -> DeviceBuffers:
    """Device buffers holding a copy of NumPy buffers of one environment per task."""
    n_tasks, capacity = buffers.data.action.shape[:2]
    opened = np.zeros(n_tasks, np.int64) if buffers.open is None else np.asarray(buffers.open)
    if opened.shape != (n_tasks,):
        raise UserError(f"device buffers hold one environment per task: {opened.shape[0]} open "
                        f"counts for {n_tasks} tasks")
    steps = buffers.data.steps
    if steps is None:
        steps = np.ones((n_tasks, capacity), np.int32)
    data = Transitions(*(jnp.asarray(field) for field in buffers.data._replace(steps=steps)))
    return DeviceBuffers(
        data._replace(steps=data.steps.astype(jnp.int32)), jnp.asarray(buffers.size, jnp.int32),
        jnp.asarray(buffers.cursor, jnp.int32), jnp.asarray(opened, jnp.int32))
