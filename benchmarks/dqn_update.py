"""The DQN learner's jitted update against its FLOP floor (issue 17: within 1.5x of it).

Run from the repository root::

    .venv/bin/python benchmarks/dqn_update.py            # about 1 minute
    .venv/bin/python benchmarks/dqn_update.py --quick    # a smoke run

It prints a table and writes ``benchmarks/results/dqn_update.json``. Everything runs in one
process with one thread (the script re-executes itself with ``OPENBLAS_NUM_THREADS=1`` and XLA's
one-thread flags, as ``benchmarks/sac_update.py``'s floor does): the setting of one of two
worker processes on this machine.

What is timed: ``otshare.agents.dqn.update`` (jitted; double, dueling, Huber; inputs on the
device; ``block_until_ready`` after every call) on a batch of ``B`` MiniGrid ``7 x 7 x 3`` uint8
observations with 7 actions, for the flat MLP (``minigrid-dqn``'s head without its encoder) and
for the conv encoder of ``minigrid-dqn``, at ``B`` = 64 (``DQNConfig``'s) and 256.

FLOP floor: the update's matrix products, each timed in NumPy (OpenBLAS, one thread) at its exact
shape, summed. A convolution counts as the product of its im2col matrix, ``(B * positions,
kh * kw * c_in) @ (kh * kw * c_in, c_out)``: conv1 on 7x7x3 gives 6x6 positions, conv2 (after a
2x2 max-pool, 3x3x16) 2x2, conv3 1x1. One update makes three forward passes (online Q at ``s``
with gradients, online Q at ``s'`` for the double pick, target Q at ``s'``) and one backward pass
(weight gradients of every layer, input gradients of every layer but the first). The max-pool,
ReLUs, preprocessing, Huber loss, Adam and Polyak steps are elementwise and left out; so is the
im2col copy, which a convolution library does not need. The ratio is the update's time over the
floor; 1.0 would be the matmuls at BLAS speed and nothing else.

Baseline for the conv rows: the same update with flax's own ``nn.Conv`` and ``nn.max_pool`` in
the encoder (the encoder before 2026-12-18; ``otshare.agents.networks.ConvEncoder`` now computes
the same convolutions as im2col products), timed in the same process; ``vs_flax_conv`` is its
time over the update's.

Baseline for every row: :func:`leafwise_update_body`, the update as it was before 2026-12-21,
with the parameters, the target's and the Adam moments kept as trees and every step run leaf
by leaf (``dqn.DQNState`` now keeps each as one vector);
``vs_leafwise`` is its time over the update's; the script checks first that both give the same
parameters after 20 updates (to 1e-5; ``leafwise_max_abs_diff_after_20``). Statistics: the
floor is the best of its repeats (a floor); ours, the baseline and the trainer's call are
medians of interleaved repeats. And the trainer's own call, as
``benchmarks/sac_update.py`` times it for SAC: ``otshare.train.steps.replay_steps(dqn).self_step``,
the update ``vmap``-ped over 3 tasks (MT3's), per agent-update (``vmapped3_s``, ratio
``vmapped3_ratio``). And what ``minigrid-al``'s advantage-learning target adds (one more
forward pass of the target network, at ``s``, batched with the one at ``s'``):
``advantage_learning_cost``, its update's time over the plain update's, interleaved with them.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_update import ONE_THREAD_XLA, interleaved, result_header, write_result  # noqa: E402

N_ACTIONS = 7
TARGET = 1.5
BATCHES = (64, 256)


def layers(encoder: str, hidden=(64, 64), n_actions: int = N_ACTIONS) -> list[tuple[int, int, int]]:
    """``(positions, k, n)`` of every layer as a matrix product per sample: a sample multiplies a
    ``(positions, k)`` matrix by the layer's ``(k, n)`` weights (dueling head: ``n_actions + 1``
    outputs)."""
    out = []
    if encoder == "conv":
        out += [(36, 2 * 2 * 3, 16), (4, 2 * 2 * 16, 32), (1, 2 * 2 * 32, 64)]
        width = 64
    else:
        width = 7 * 7 * 3
    for h in (*hidden, n_actions + 1):
        out.append((1, width, h))
        width = h
    return out


def gemm_shapes(encoder: str, batch: int) -> list[tuple[int, int, int, int]]:
    """``(m, k, n, count)`` of every product of one update (module docstring).

    >>> [s for s in gemm_shapes("flat", 64)][:3]
    [(64, 147, 64, 3), (147, 64, 64, 1), (64, 64, 64, 3)]
    """
    shapes = []
    for i, (pos, k, n) in enumerate(layers(encoder)):
        m = batch * pos
        shapes.append((m, k, n, 3))  # forward: three passes
        shapes.append((k, m, n, 1))  # weight gradient: one backward pass
        if i > 0:
            shapes.append((m, n, k, 1))  # input gradient (not of the data layer)
    return shapes


def update_flops(encoder: str, batch: int) -> int:
    return sum(2 * m * k * n * c for m, k, n, c in gemm_shapes(encoder, batch))


def best_time(fn, calls: int, repeats: int) -> float:
    fn()
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t) / calls)
    return best


def floor_seconds(encoder: str, batch: int, quick: bool) -> float:
    import numpy as np

    rng = np.random.default_rng(0)
    total = 0.0
    for m, k, n, count in gemm_shapes(encoder, batch):
        a = rng.standard_normal((m, k), dtype=np.float32)
        b = rng.standard_normal((k, n), dtype=np.float32)
        total += count * best_time(lambda: a @ b, 200 if quick else 1000, 3 if quick else 7)
    return total


def flax_conv_seconds(batch: int, quick: bool) -> float:
    """``update_seconds("conv", ...)`` with ``networks.FlaxConvEncoder`` in the network."""
    import jax

    from otshare.agents import networks

    from otshare.agents import dqn

    ours = networks.ConvEncoder
    networks.ConvEncoder = networks.FlaxConvEncoder
    try:
        jax.clear_caches()
        dqn._unravel.cache_clear()  # the parameter tree's names follow the encoder class
        return update_seconds("conv", batch, quick)
    finally:
        networks.ConvEncoder = ours
        jax.clear_caches()
        dqn._unravel.cache_clear()


def leafwise_update_body(state, batch, weight, key):
    """``dqn.update_body`` before 2026-12-21 (the baseline): the same loss, clipped Adam step,
    Polyak target and guard, on a state whose ``q_params``, ``q_target_params`` and optimiser
    moments are parameter trees, leaf by leaf."""
    import jax
    import jax.numpy as jnp
    import optax

    from otshare.agents import dqn

    config, spec = state.config, state.spec

    def q(params, obs):
        out = dqn._q_net(spec, config).apply(params, obs)
        return out[..., :1] + out[..., 1:] - out[..., 1:].mean(axis=-1, keepdims=True)

    target = jax.lax.stop_gradient(dqn.td_target(
        q(state.q_params, batch.next_obs), q(state.q_target_params, batch.next_obs),
        batch.reward, batch.terminated, config.gamma, config.double))

    def loss_fn(params):
        q_a = jnp.take_along_axis(q(params, batch.obs), batch.action[:, None], axis=-1)[:, 0]
        return jnp.mean(weight * optax.huber_loss(q_a - target, delta=1.0))

    loss, grads = jax.value_and_grad(loss_fn)(state.q_params)
    updates, opt_state = dqn._optimiser(config).update(grads, state.opt_state, state.q_params)
    params = optax.apply_updates(state.q_params, updates)
    step = state.step + 1
    move = (step % config.target_network_frequency) == 0
    target_params = jax.tree.map(lambda new, old: jnp.where(move, new, old),
                                 optax.incremental_update(params, state.q_target_params,
                                                          config.tau),
                                 state.q_target_params)
    new_state = state.replace(q_params=params, q_target_params=target_params,
                              opt_state=opt_state, step=step)
    active = jnp.any(weight != 0)
    new_state = jax.tree.map(lambda new, old: jnp.where(active, new, old), new_state, state)
    return new_state, {"q_loss": loss}


def _inputs(encoder: str, batch: int, n_tasks: int | None = None, advantage_learning=0.0):
    """A state (stacked over ``n_tasks`` if given), a batch and weights on the device."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from otshare.agents import dqn
    from otshare.agents.config import DQNConfig
    from otshare.agents.networks import EnvSpec
    from otshare.train import steps as rnd

    spec = EnvSpec((7, 7, 3), N_ACTIONS, "image", (0.1, 0.2, 0.5))  # MiniGrid's scaling
    config = DQNConfig(encoder=encoder, batch_size=batch, advantage_learning=advantage_learning)
    lead = () if n_tasks is None else (n_tasks,)
    if n_tasks is None:
        state = dqn.init(jax.random.PRNGKey(0), spec, config)
    else:
        state = rnd.stack([dqn.init(jax.random.PRNGKey(i), spec, config) for i in range(n_tasks)])
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.integers(0, 6, lead + (batch, 7, 7, 3)), jnp.uint8)
    batch_ = dqn.Batch(obs, jnp.asarray(rng.integers(0, N_ACTIONS, lead + (batch,)), jnp.int32),
                       jnp.asarray(rng.random(lead + (batch,)), jnp.float32), obs,
                       jnp.zeros(lead + (batch,), jnp.float32), None)
    return state, batch_, jnp.ones(lead + (batch,))


def leafwise_fn(encoder: str, batch: int):
    """One call of :func:`leafwise_update_body` (the baseline), as :func:`update_fn`."""
    import jax
    import jax.numpy as jnp

    from otshare.agents import dqn

    state, batch_, weight = _inputs(encoder, batch)
    tree = dqn.params_tree(state)
    state = state.replace(q_params=tree, q_target_params=jax.tree.map(jnp.copy, tree),
                          opt_state=dqn._optimiser(state.config).init(tree))
    step_fn, key, holder = jax.jit(leafwise_update_body), jax.random.PRNGKey(1), [state]

    def step():
        holder[0], _ = step_fn(holder[0], batch_, weight, key)
        jax.block_until_ready(holder[0].q_params)

    return step


def vmapped_fn(encoder: str, batch: int, n_tasks: int):
    """One call of the trainer's ``self_step`` over ``n_tasks`` stacked agents (``n_tasks``
    agent-updates)."""
    import jax

    from otshare.agents import dqn
    from otshare.train import steps as rnd

    states, batch_, _ = _inputs(encoder, batch, n_tasks)
    self_step = rnd.replay_steps(dqn).self_step
    holder = [states, jax.random.PRNGKey(1)]

    def step():
        holder[0], _, holder[1] = self_step(holder[0], batch_, holder[1])
        jax.block_until_ready(holder[0].q_params)

    return step


def baseline_difference(encoder: str, batch: int, updates: int = 20) -> float:
    """Largest absolute difference of the online parameters after ``updates`` updates of
    ``dqn.update`` and of :func:`leafwise_update_body` from the same state and batch (float32
    rounding only, else the baseline is not the same update)."""
    import jax
    import jax.numpy as jnp
    from jax.flatten_util import ravel_pytree

    from otshare.agents import dqn

    state, batch_, weight = _inputs(encoder, batch)
    tree = dqn.params_tree(state)
    old = state.replace(q_params=tree, q_target_params=jax.tree.map(jnp.copy, tree),
                        opt_state=dqn._optimiser(state.config).init(tree))
    leafwise, key = jax.jit(leafwise_update_body), jax.random.PRNGKey(1)
    for _ in range(updates):
        state, _ = dqn.update(state, batch_, weight, key)
        old, _ = leafwise(old, batch_, weight, key)
    return float(jnp.max(jnp.abs(state.q_params - ravel_pytree(old.q_params)[0])))


def kernel_counts(encoder: str, batch: int) -> dict:
    """Fusions and arguments of the compiled update's entry computation (XLA's HLO text), for
    ``dqn.update_body`` and :func:`leafwise_update_body`: what a call launches and passes."""
    import jax
    import jax.numpy as jnp

    from otshare.agents import dqn

    state, batch_, weight = _inputs(encoder, batch)
    tree = dqn.params_tree(state)
    old = state.replace(q_params=tree, q_target_params=jax.tree.map(jnp.copy, tree),
                        opt_state=dqn._optimiser(state.config).init(tree))
    out = {}
    for name, fn, st in (("update", dqn.update_body, state), ("leafwise", leafwise_update_body, old)):
        text = jax.jit(fn).lower(st, batch_, weight, jax.random.PRNGKey(1)).compile().as_text()
        entry = text[text.index("ENTRY"):].split("\n}")[0].splitlines()[1:]
        out[name] = {"fusions": sum(" fusion(" in line for line in entry),
                     "parameters": sum(" parameter(" in line for line in entry)}
    return out


def update_fn(encoder: str, batch: int, advantage_learning: float = 0.0):
    """One call of the jitted ``dqn.update`` (inputs on the device, blocking on the result);
    ``advantage_learning`` > 0: ``minigrid-al``'s target (one more pass of the target network,
    at ``s``)."""
    import jax

    from otshare.agents import dqn

    state, batch_, weight = _inputs(encoder, batch, advantage_learning=advantage_learning)
    key, holder = jax.random.PRNGKey(1), [state]

    def step():
        holder[0], metrics = dqn.update(holder[0], batch_, weight, key)
        jax.block_until_ready(holder[0].q_params)

    return step


def update_seconds(encoder: str, batch: int, quick: bool) -> float:
    """Best time of :func:`update_fn` (the ``nn.Conv`` baseline's measure)."""
    return best_time(update_fn(encoder, batch), 100 if quick else 500, 3 if quick else 7)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/dqn_update.json"))
    args = parser.parse_args()
    if os.environ.get("XLA_FLAGS") != ONE_THREAD_XLA:  # one thread for XLA and OpenBLAS
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   XLA_FLAGS=ONE_THREAD_XLA)
        sys.exit(subprocess.call([sys.executable, __file__, *sys.argv[1:]], env=env))
    import numpy as np

    rows, targets = [], []
    print(f"{'encoder':8s} {'batch':>5s} {'MFLOP':>7s} {'floor us':>9s} {'update us':>10s} ratio"
          f" {'leafwise us':>11s} {'vs leafwise':>11s} {'vmapped3 us':>11s} {'ratio':>6s}")
    for encoder in ("flat", "conv"):
        for batch in BATCHES:
            floor = floor_seconds(encoder, batch, args.quick)
            diff = baseline_difference(encoder, batch)
            if diff > 1e-5:
                sys.exit(f"the leaf-by-leaf baseline differs from dqn.update by {diff:.2e} "
                         "after 20 updates: it no longer times the same update")
            samples = interleaved({"update": update_fn(encoder, batch),
                                   "leafwise": leafwise_fn(encoder, batch),
                                   "vmapped3": vmapped_fn(encoder, batch, 3),
                                   "advantage": update_fn(encoder, batch, 0.9)},
                                  5 if args.quick else 15, 0.05 if args.quick else 0.2)
            took, leafwise, vmapped = (float(np.median(samples[k])) for k in
                                       ("update", "leafwise", "vmapped3"))
            vmapped /= 3  # per agent-update
            advantage = float(np.median(samples["advantage"]))
            row = {"encoder": encoder, "batch": batch, "mflop": update_flops(encoder, batch) / 1e6,
                   "floor_s": floor, "update_s": took, "ratio": took / floor,
                   "leafwise_update_s": leafwise, "vs_leafwise": leafwise / took,
                   "leafwise_max_abs_diff_after_20": diff,
                   "kernels": kernel_counts(encoder, batch),
                   "vmapped3_s": vmapped, "vmapped3_ratio": vmapped / floor,
                   "advantage_learning_update_s": advantage,
                   "advantage_learning_cost": advantage / took}
            if encoder == "conv":
                row["flax_conv_update_s"] = flax_conv_seconds(batch, args.quick)
                row["vs_flax_conv"] = row["flax_conv_update_s"] / took
            rows.append(row)
            print(f"{encoder:8s} {batch:5d} {row['mflop']:7.2f} {floor * 1e6:9.1f} "
                  f"{took * 1e6:10.1f} {row['ratio']:5.2f} {leafwise * 1e6:11.1f} "
                  f"{row['vs_leafwise']:11.2f} {vmapped * 1e6:11.1f} {row['vmapped3_ratio']:6.2f}"
                  + f"   advantage learning x{row['advantage_learning_cost']:.2f}"
                  + f"   fusions {row['kernels']['update']['fusions']} "
                  f"(leaf by leaf {row['kernels']['leafwise']['fusions']})"
                  + (f"   nn.Conv {row['flax_conv_update_s'] * 1e6:.1f} us, "
                     f"{row['vs_flax_conv']:.2f}x" if encoder == "conv" else ""))
            targets.append({"name": f"dqn update / FLOP floor ({encoder}, batch {batch})",
                            "value": row["ratio"], "target": TARGET,
                            "met": row["ratio"] <= TARGET})
            targets.append({"name": f"trainer's vmapped dqn update, 3 tasks, per agent-update / "
                                    f"FLOP floor ({encoder}, batch {batch})",
                            "value": row["vmapped3_ratio"], "target": TARGET,
                            "met": row["vmapped3_ratio"] <= TARGET})
    write_result(args.out, {**result_header("dqn_update", "python benchmarks/dqn_update.py",
                                            args.quick),
                            "threads": {"XLA_FLAGS": os.environ.get("XLA_FLAGS"),
                                        "OPENBLAS_NUM_THREADS": "1"},
                            "load_average": os.getloadavg(), "rows": rows, "targets": targets})


if __name__ == "__main__":
    main()
