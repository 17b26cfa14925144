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
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_update import ONE_THREAD_XLA, result_header, write_result  # noqa: E402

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

    ours = networks.ConvEncoder
    networks.ConvEncoder = networks.FlaxConvEncoder
    try:
        jax.clear_caches()
        return update_seconds("conv", batch, quick)
    finally:
        networks.ConvEncoder = ours
        jax.clear_caches()


def update_seconds(encoder: str, batch: int, quick: bool) -> float:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from otshare.agents import dqn
    from otshare.agents.config import DQNConfig
    from otshare.agents.networks import EnvSpec

    spec = EnvSpec((7, 7, 3), N_ACTIONS, "image", (0.1, 0.2, 0.5))  # MiniGrid's scaling
    state = dqn.init(jax.random.PRNGKey(0), spec, DQNConfig(encoder=encoder, batch_size=batch))
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.integers(0, 6, (batch, 7, 7, 3)), jnp.uint8)
    batch_ = dqn.Batch(obs, jnp.asarray(rng.integers(0, N_ACTIONS, batch), jnp.int32),
                       jnp.asarray(rng.random(batch), jnp.float32), obs,
                       jnp.zeros(batch, jnp.float32), None)
    weight, key = jnp.ones(batch), jax.random.PRNGKey(1)
    holder = [state]

    def step():
        holder[0], metrics = dqn.update(holder[0], batch_, weight, key)
        jax.block_until_ready(holder[0].q_params)

    return best_time(step, 100 if quick else 500, 3 if quick else 7)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/dqn_update.json"))
    args = parser.parse_args()
    if os.environ.get("XLA_FLAGS") != ONE_THREAD_XLA:  # one thread for XLA and OpenBLAS
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   XLA_FLAGS=ONE_THREAD_XLA)
        sys.exit(subprocess.call([sys.executable, __file__, *sys.argv[1:]], env=env))
    rows, targets = [], []
    print(f"{'encoder':8s} {'batch':>5s} {'MFLOP':>7s} {'floor us':>9s} {'update us':>10s} ratio")
    for encoder in ("flat", "conv"):
        for batch in BATCHES:
            floor = floor_seconds(encoder, batch, args.quick)
            took = update_seconds(encoder, batch, args.quick)
            row = {"encoder": encoder, "batch": batch, "mflop": update_flops(encoder, batch) / 1e6,
                   "floor_s": floor, "update_s": took, "ratio": took / floor}
            if encoder == "conv":
                row["flax_conv_update_s"] = flax_conv_seconds(batch, args.quick)
                row["vs_flax_conv"] = row["flax_conv_update_s"] / took
            rows.append(row)
            print(f"{encoder:8s} {batch:5d} {row['mflop']:7.2f} {floor * 1e6:9.1f} "
                  f"{took * 1e6:10.1f} {row['ratio']:.2f}"
                  + (f"   nn.Conv {row['flax_conv_update_s'] * 1e6:.1f} us, "
                     f"{row['vs_flax_conv']:.2f}x" if encoder == "conv" else ""))
            targets.append({"name": f"dqn update / FLOP floor ({encoder}, batch {batch})",
                            "value": row["ratio"], "target": TARGET,
                            "met": row["ratio"] <= TARGET})
    write_result(args.out, {**result_header("dqn_update", "python benchmarks/dqn_update.py",
                                            args.quick),
                            "threads": {"XLA_FLAGS": os.environ.get("XLA_FLAGS"),
                                        "OPENBLAS_NUM_THREADS": "1"},
                            "rows": rows, "targets": targets})


if __name__ == "__main__":
    main()
