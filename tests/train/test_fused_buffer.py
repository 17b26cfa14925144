"""The device replay buffer equals the NumPy one, step by step, for one environment per task."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from otshare.train import buffer
from otshare.train.buffer import Transitions
from otshare.train.fused.buffer import (
    DeviceBuffers,
    add_device,
    from_host,
    gather_rows,
    init_device_buffers,
    sample_device,
    sample_device_field,
    to_host,
)

N_TASKS, OBS = 3, (7, 7, 3)
GAMMA = 0.9
add_jit = jax.jit(add_device, static_argnums=(3, 4))
sample_jit = jax.jit(sample_device, static_argnums=2)


def _steps(rng, n_steps, n_tasks=N_TASKS):
    """Random transitions (one per task per step) and episode ends (about 1 in 5 per task);
    an ended episode is terminated half the time, truncated otherwise."""
    out = []
    for _ in range(n_steps):
        ended = rng.random(n_tasks) < 0.2
        terminated = (ended & (rng.random(n_tasks) < 0.5)).astype(np.float32)
        step = Transitions(
            obs=rng.integers(0, 256, (n_tasks,) + OBS, dtype=np.uint8),
            action=rng.integers(0, 7, n_tasks).astype(np.int32),
            reward=rng.standard_normal(n_tasks).astype(np.float32),
            next_obs=rng.integers(0, 256, (n_tasks,) + OBS, dtype=np.uint8),
            terminated=terminated,
            position=rng.integers(0, 9, (n_tasks, 2)).astype(np.float32),
            info=np.zeros((n_tasks, 0), np.float32),
        )
        out.append((step, ended))
    return out


def _to_device(step):
    return jax.tree.map(jnp.asarray, step)


def _assert_same(dev: DeviceBuffers, host: buffer.ReplayBuffers):
    for name, d, h in zip(Transitions._fields, dev.data, host.data):
        assert np.asarray(d).dtype == h.dtype, name
        np.testing.assert_array_equal(np.asarray(d), h, err_msg=name)
    assert int(dev.size) == host.size and int(dev.cursor) == host.cursor
    np.testing.assert_array_equal(np.asarray(dev.open), host.open)


def _assert_trees_equal(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("n_step, capacity", [(1, 16), (3, 16), (3, 2)])
def test_add_device_equals_numpy_add_after_every_step(n_step, capacity):
    """40 steps through a ring of 16 rows (or 2, fewer than n_step) wrap it; every field, size,
    cursor and open count agree exactly after each step."""
    host = buffer.init_buffers(N_TASKS, capacity, OBS, np.uint8)
    dev = init_device_buffers(N_TASKS, capacity, OBS)
    _assert_same(dev, host)
    for step, ended in _steps(np.random.default_rng(n_step), 40):
        host = buffer.add(host, step, ended, n_step=n_step, gamma=GAMMA, streams=1)
        dev = add_jit(dev, _to_device(step), jnp.asarray(ended), n_step, GAMMA)
        _assert_same(dev, host)
    if n_step > 1:
        assert (host.data.steps > 1).any() and (host.data.steps == 1).any()


def test_add_device_takes_no_info_and_ignores_steps():
    host = buffer.init_buffers(N_TASKS, 8, OBS, np.uint8)
    dev = init_device_buffers(N_TASKS, 8, OBS)
    for step, ended in _steps(np.random.default_rng(5), 12):
        host = buffer.add(host, step, ended, n_step=3, gamma=GAMMA)
        given = _to_device(step)._replace(info=None, steps=jnp.full(N_TASKS, 9, jnp.int32))
        dev = add_jit(dev, given, jnp.asarray(ended), 3, GAMMA)
        _assert_same(dev, host)


def _filled(n_steps, capacity=16, seed=0, n_step=3):
    host = buffer.init_buffers(N_TASKS, capacity, OBS, np.uint8)
    for step, ended in _steps(np.random.default_rng(seed), n_steps):
        host = buffer.add(host, step, ended, n_step=n_step, gamma=GAMMA)
    return host


def test_gather_rows_equals_numpy_fancy_indexing():
    host = _filled(20)
    rng = np.random.default_rng(1)
    tasks = np.array([2, 0, 2, 1])
    idx = rng.integers(0, host.size, (4, 8))
    got = jax.jit(gather_rows)(from_host(host), jnp.asarray(tasks), jnp.asarray(idx))
    for name, g, field in zip(Transitions._fields, got, host.data):
        assert g.shape == (4, 8) + field.shape[2:], name
        np.testing.assert_array_equal(np.asarray(g), field[tasks[:, None], idx], err_msg=name)


def _numbered(n_rows, capacity):
    """Device buffers with ``n_rows`` rows added; row k of task t has action 10 * t + k + 1."""
    dev = init_device_buffers(N_TASKS, capacity, OBS)
    for k, (step, ended) in enumerate(_steps(np.random.default_rng(2), n_rows)):
        step = step._replace(action=10 * np.arange(N_TASKS, dtype=np.int32) + k + 1)
        dev = add_jit(dev, _to_device(step), jnp.asarray(ended), 1, GAMMA)
    return dev


def test_sample_device_draws_only_filled_rows_of_the_asked_tasks():
    dev = _numbered(5, 100)
    tasks = jnp.array([0, 2, 1, 2])
    batch = sample_jit(dev, tasks, 1000, jax.random.key(3))
    assert batch.obs.shape == (4, 1000) + OBS and batch.action.shape == (4, 1000)
    for m, t in enumerate(np.asarray(tasks)):
        assert set(np.asarray(batch.action[m]).tolist()) == {10 * t + k + 1 for k in range(5)}
    assert not np.array_equal(batch.action[1], batch.action[3])  # independent per entry
    field = jax.jit(sample_device_field, static_argnums=(1, 3))
    obs = field(dev, "obs", tasks, 1000, jax.random.key(3))
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(batch.obs))


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _seed(tree, i):
    """Entry ``i`` of the leading (seed) axis of every array, as NumPy."""
    return jax.tree.map(lambda x: np.asarray(x)[i], tree)


def test_vmap_over_seeds_equals_each_unbatched_run():
    """Two buffers at different cursors and sizes, stacked on a seed axis: vmapped adds and
    samples give what each buffer gives alone."""
    starts = [init_device_buffers(N_TASKS, 8, OBS), from_host(_filled(5, capacity=8, seed=7))]
    stacked = _stack(starts)
    add_v = jax.jit(jax.vmap(functools.partial(add_device, n_step=3, gamma=GAMMA)))
    streams = [_steps(np.random.default_rng(10 + s), 20) for s in range(2)]
    alone = list(starts)
    for k in range(20):
        steps = [_to_device(streams[s][k][0]) for s in range(2)]
        ends = [jnp.asarray(streams[s][k][1]) for s in range(2)]
        stacked = add_v(stacked, _stack(steps), jnp.stack(ends))
        for s in range(2):
            alone[s] = add_jit(alone[s], steps[s], ends[s], 3, GAMMA)
            _assert_trees_equal(_seed(stacked, s), alone[s])
    assert int(stacked.cursor[0]) != int(stacked.cursor[1])

    small = [_numbered(3, 100), _numbered(6, 100)]
    stacked = _stack(small)
    keys = jax.random.split(jax.random.key(4), 2)
    tasks = jnp.array([1, 0])
    sample_v = jax.jit(jax.vmap(sample_device, in_axes=(0, None, None, 0)), static_argnums=2)
    batches = sample_v(stacked, tasks, 500, keys)
    for s in range(2):
        _assert_trees_equal(_seed(batches, s),
                            sample_jit(small[s], tasks, 500, keys[s]))
    assert np.asarray(batches.action[0]).max() % 10 == 3
    assert np.asarray(batches.action[1]).max() % 10 == 6


def test_to_host_and_from_host_round_trip():
    host = _filled(23, capacity=16)
    dev = from_host(host)
    _assert_same(dev, host)
    back = to_host(dev)
    assert back.open.dtype == np.int64 and isinstance(back.size, int)
    _assert_same(dev, back)
    _assert_trees_equal(from_host(back), dev)
    # the copy is writable and both sides go on alike
    for step, ended in _steps(np.random.default_rng(8), 6):
        back = buffer.add(back, step, ended, n_step=3, gamma=GAMMA)
        dev = add_jit(dev, _to_device(step), jnp.asarray(ended), 3, GAMMA)
        _assert_same(dev, back)


def test_from_host_refuses_several_envs_per_task():
    host = buffer.init_buffers(N_TASKS, 4, OBS, np.uint8, streams=2)
    with pytest.raises(ValueError, match="one environment per task"):
        from_host(host)


def test_add_device_in_a_scan_equals_numpy_add():
    """The fused use: a window of steps as one ``lax.scan`` ends where the NumPy adds end."""
    steps = _steps(np.random.default_rng(6), 30)
    host = buffer.init_buffers(N_TASKS, 16, OBS, np.uint8)
    for step, ended in steps:
        host = buffer.add(host, step, ended, n_step=3, gamma=GAMMA)
    xs = _stack([_to_device(s) for s, _ in steps])
    ends = jnp.stack([jnp.asarray(e) for _, e in steps])

    def body(bufs, x):
        return add_device(bufs, *x, 3, GAMMA), None

    window = jax.jit(lambda bufs, xs, ends: jax.lax.scan(body, bufs, (xs, ends))[0])
    _assert_same(window(init_device_buffers(N_TASKS, 16, OBS), xs, ends), host)
