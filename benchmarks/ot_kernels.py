"""Benchmark otshare's OT kernels against POT in the same run (issue 2).

Run from the repository root::

    .venv/bin/python benchmarks/ot_kernels.py            # full run, about 2-3 minutes on 2 cores
    .venv/bin/python benchmarks/ot_kernels.py --quick    # smoke run, under 30 s

It prints Markdown tables and writes ``benchmarks/results/ot_kernels.json`` (all figures, machine,
versions, date, command, targets) and a ``.md`` copy of the tables next to it.

What is compared (all inputs seeded float32, ``x ~ N(0, 1)``, ``y ~ N(0.5, 1)``, shape (n, d)):

* **Sliced distance, p = 1.** POT's ``ot.sliced_wasserstein_distance(x, y, n_projections=L,
  seed=0, p=1)`` (it draws its directions on every call, so it is compared with our variant that
  also draws fresh directions on every call, which is what training does: new directions at every
  update) against ``sliced_wasserstein_sorted`` with ``random_directions(L, d, rng, float32)``
  from a persistent Generator ("host, fresh dirs" = *as training computes it*). Also timed:
  POT's default ``p=2`` (reported only), POT on float64 copies of the inputs, our host kernel with
  precomputed directions, and the jitted JAX kernel (precomputed device directions,
  ``block_until_ready``). The speedup target uses the faster of POT's float32 and float64 calls.
* **Sinkhorn distance <P, M>.** POT's ``ot.sinkhorn2(a, b, M, reg, method="sinkhorn_log")`` against
  ``sinkhorn_log_jax`` on the *same precomputed float32 cost matrix* (cost build in neither); the
  cost build is timed separately (``ot.dist`` and ``cost_matrix_jax``) and an "incl. cost" figure is
  given for both (POT: ``ot.dist`` + solver; ours: the fused ``sinkhorn_distance_jax``).
  Stopping rules differ: POT stops when the L2 norm of the column-marginal error is below
  ``stopThr``, checked every 10th iteration; ours stops when the L1 row-marginal error is below
  ``tol``, checked every iteration. Both get the same threshold (1e-5), which makes ours the stricter
  (an L1 norm is never below the L2 norm of the same vector); afterwards both plans are scored with
  one common measure, the float64 L1 error of both marginals. ``reg`` is relative to the median of
  ``M`` (0.01, 0.05, 0.5 times it).

Timing: every callable is called twice to warm up (JIT compile), the number of calls per repeat is
calibrated to take at least ``min_time``, and the repeats of the callables of one case are
*interleaved* (A B C A B C ...) so that load from other processes on the machine hits all of them
alike; the figure is the median over repeats of the mean time per call. Thread settings are left as
the process has them (nothing is changed; they are recorded in the JSON), and all calls run in one
process.

The functions whose names start with ``exp_`` are EXPERIMENTS, prototypes of faster kernels that are
not part of ``otshare`` (see the JSON's ``experiments`` and ``findings``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import sys
import time
import warnings
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import ot
from jax.scipy.special import logsumexp

from otshare.ot import random_directions, sliced_wasserstein_sorted
from otshare.sharing import OTConfig, decide, make_rule, rule_inputs
from otshare.ot.kernels import (
    cost_matrix_jax,
    sinkhorn_distance_jax,
    sinkhorn_log_jax,
    sliced_wasserstein_jax,
)

SIZES = (64, 256, 1024)
DIMS = (2, 147)
PROJECTIONS = (50, 128)
REG_FRACTIONS = (0.01, 0.05, 0.5)  # reg = fraction * median(M)
TOL = 1e-5
MAX_ITER = 5000
TARGET_CASE = {"n": 256, "d": 147, "L": 50}
SLICED_TARGET = 20.0
SINKHORN_TARGET = 5.0


# --------------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------------


def measure(funcs: dict, *, repeats: int, min_time: float, warmup: int = 2) -> dict:
    """Median (over interleaved repeats) of the mean time per call, in ms, for each callable."""
    numbers = {}
    for name, fn in funcs.items():
        elapsed = 0.0
        for _ in range(warmup):
            t0 = time.perf_counter()
            fn()
            elapsed = time.perf_counter() - t0
        numbers[name] = max(1, math.ceil(min_time / max(elapsed, 1e-7)))
    samples = {name: [] for name in funcs}
    names = list(funcs)
    for r in range(repeats):
        order = names[r % len(names) :] + names[: r % len(names)]  # rotate to spread drift
        for name in order:
            fn, k = funcs[name], numbers[name]
            t0 = time.perf_counter()
            for _ in range(k):
                fn()
            samples[name].append((time.perf_counter() - t0) / k * 1e3)
    return {
        name: {
            "median_ms": float(np.median(s)),
            "min_ms": float(np.min(s)),
            "max_ms": float(np.max(s)),
            "calls_per_repeat": numbers[name],
            "repeats": repeats,
        }
        for name, s in samples.items()
    }


def rel(a: float, b: float) -> float:
    return float(abs(a - b) / max(abs(b), 1e-300))


def make_inputs(n: int, d: int, seed: int = 0):
    rng = np.random.default_rng(seed + 1000 * n + d)
    x = rng.standard_normal((n, d)).astype(np.float32)
    y = (rng.standard_normal((n, d)) + 0.5).astype(np.float32)
    return x, y


# --------------------------------------------------------------------------------------------
# EXPERIMENTS (prototypes, not part of otshare)
# --------------------------------------------------------------------------------------------


def exp_host_sliced_fresh(x, y, n_projections, rng, p=1.0):
    """EXPERIMENT: host sliced kernel with float32 direction draws and an (L, n) layout.

    Draws the normals directly in float32 (``random_directions`` draws float64 then casts) and
    projects as ``theta^T x^T`` so that each projection is a contiguous row, which NumPy sorts
    faster than a strided column. Same quantity as ``sliced_wasserstein_sorted``.
    """
    theta = rng.standard_normal((n_projections, x.shape[1]), dtype=np.float32)
    theta /= np.linalg.norm(theta, axis=1, keepdims=True)
    px = np.sort(theta @ x.T, axis=1)
    py = np.sort(theta @ y.T, axis=1)
    diff = np.abs(px - py)
    if p == 1:
        return float(diff.mean(dtype=np.float64))
    return float(np.mean(diff.astype(np.float64) ** p) ** (1.0 / p))


_POOL: dict = {}


def exp_host_sliced_pool(x, y, n_projections, rng, pool_size=1 << 16):
    """EXPERIMENT: fresh directions per call gathered from a pre-drawn pool of unit vectors.

    Drawing L*d normals per update is about half of the host kernel's time at n=256, d=147, L=50.
    Sampling L rows (with replacement) from a fixed pool of 65536 directions drawn uniformly on the
    sphere once costs one small integer draw and a gather; the directions are i.i.d. draws from the
    pool's empirical distribution, whose difference from the uniform law is negligible next to the
    Monte-Carlo error of L = 50 directions (it is a resampling, like a bootstrap of the sphere).
    """
    d = x.shape[1]
    if d not in _POOL:
        _POOL[d] = np.ascontiguousarray(random_directions(pool_size, d, seed=12345, dtype=np.float32).T)
    theta = _POOL[d][rng.integers(0, pool_size, n_projections)]  # (L, d)
    px = np.sort(theta @ x.T, axis=1)
    py = np.sort(theta @ y.T, axis=1)
    return float(np.abs(px - py).mean(dtype=np.float64))


@jax.jit
def exp_sliced_jax_host_sort(x, y, directions):
    """EXPERIMENT: jittable sliced SW_1 whose sort runs in NumPy through ``jax.pure_callback``.

    XLA:CPU's sort is the slow part of ``sliced_wasserstein_jax`` on CPU; a host callback keeps
    the kernel inside ``jax.jit`` (for a CPU training step) at NumPy's sort speed. Not for GPU
    (it would copy to host) and not differentiable as written (would need a custom VJP that
    gathers with the sort permutation).
    """
    both = jnp.stack([directions.T @ x.T, directions.T @ y.T])  # (2, L, n), rows contiguous
    s = jax.pure_callback(
        lambda a: np.sort(a, axis=-1), jax.ShapeDtypeStruct(both.shape, both.dtype), both
    )
    return jnp.mean(jnp.abs(s[0] - s[1]))


def _lse_plain(z, axis):
    m = jax.lax.stop_gradient(jnp.max(z, axis=axis, keepdims=True))
    return jnp.squeeze(m, axis) + jnp.log(jnp.sum(jnp.exp(z - m), axis=axis))


@partial(jax.jit, static_argnames=("max_iter", "plain_lse"))
def exp_sinkhorn_log_free_error(cost, log_a, log_b, reg, tol=1e-6, max_iter=1000, plain_lse=False):
    """EXPERIMENT: the iterates and stopping rule of ``sinkhorn_log_jax``, at 2 instead of 3 n*m passes.

    ``sinkhorn_log_jax`` spends a third log-sum-exp over the whole (n, m) matrix per iteration on its
    row-marginal error. That error is free: the next f-update computes
    ``LSE_j((g_j - M_ij)/reg)`` anyway, and the rows of P(f, g) are ``a_i exp((f_i - f_next_i)/reg)``,
    so ``||P1 - a||_1 = sum_i a_i |expm1((f_i - f_next_i)/reg)|`` (O(n)). The loop carries f_next,
    which is also the next iteration's f. Potentials are kept in units of reg on ``-M/reg``
    computed once. ``plain_lse`` swaps ``jax.scipy.special.logsumexp`` for a bare max/exp/sum/log.
    Same fixed point, same iteration count, same error as ``sinkhorn_log_jax``.
    """
    reg = jnp.asarray(reg, cost.dtype)
    tol = jnp.asarray(tol, cost.dtype)
    mr = -cost / reg
    a = jnp.exp(log_a)
    lse = _lse_plain if plain_lse else (lambda z, axis: logsumexp(z, axis=axis))

    def upd_f(g):
        return log_a - lse(mr + g[None, :], 1)

    def upd_g(f):
        return log_b - lse(mr + f[:, None], 0)

    def cond(s):
        return (s[4] < max_iter) & (s[3] > tol)

    def body(s):
        f = s[2]
        g = upd_g(f)
        f_next = upd_f(g)
        err = jnp.sum(a * jnp.abs(jnp.expm1(f - f_next)))
        return (f, g, f_next, err, s[4] + 1)

    g0 = jnp.zeros_like(log_b)
    init = (jnp.zeros_like(log_a), g0, upd_f(g0), jnp.asarray(jnp.inf, cost.dtype), jnp.int32(0))
    f, g, _, err, it = jax.lax.while_loop(cond, body, init)
    plan = jnp.exp(mr + f[:, None] + g[None, :])
    return jnp.sum(plan * cost), plan, it, err


# --------------------------------------------------------------------------------------------
# Sliced
# --------------------------------------------------------------------------------------------


def bench_sliced(n, d, L, *, repeats, min_time):
    x, y = make_inputs(n, d)
    x64, y64 = x.astype(np.float64), y.astype(np.float64)
    dirs = random_directions(L, d, seed=0, dtype=np.float32)
    gen = np.random.default_rng(1)
    gen_exp = np.random.default_rng(2)
    xj, yj, dj = jnp.asarray(x), jnp.asarray(y), jnp.asarray(dirs)
    sw_jax = jax.jit(partial(sliced_wasserstein_jax, p=1.0))
    # The trainer's rule for a 2-task round: 2 pairs, D_self and D_share each = 4 distances.
    rule = make_rule("ot", OTConfig(n_projections=L))
    rule_pool = make_rule("ot", OTConfig(n_projections=L, direction_pool=65_536))
    pairs = rule_inputs(np.stack([x, y]), np.stack([y, x]), np.stack([y, x]))
    funcs = {
        "train_rule_2pairs": lambda: decide(rule, pairs, gen),
        "train_rule_pool_2pairs": lambda: decide(rule_pool, pairs, gen),
        "pot_p1": lambda: ot.sliced_wasserstein_distance(x, y, n_projections=L, seed=0, p=1),
        "pot_p1_f64": lambda: ot.sliced_wasserstein_distance(x64, y64, n_projections=L, seed=0, p=1),
        "pot_p2": lambda: ot.sliced_wasserstein_distance(x, y, n_projections=L, seed=0),
        "host_fresh": lambda: sliced_wasserstein_sorted(
            x, y, random_directions(L, d, gen, dtype=np.float32), 1
        ),
        "host_pre": lambda: sliced_wasserstein_sorted(x, y, dirs, 1),
        "jax_pre": lambda: sw_jax(xj, yj, dj).block_until_ready(),
        "exp_host_fresh_f32rows": lambda: exp_host_sliced_fresh(x, y, L, gen_exp),
        "exp_host_pool": lambda: exp_host_sliced_pool(x, y, L, gen_exp),
        "exp_jax_hostsort_pre": lambda: exp_sliced_jax_host_sort(xj, yj, dj).block_until_ready(),
    }
    t = measure(funcs, repeats=repeats, min_time=min_time)
    # Value checks on the same directions (POT with projections= is exact sort-and-match too).
    ref = float(ot.sliced_wasserstein_distance(x64, y64, projections=dirs.astype(np.float64), p=1))
    host = sliced_wasserstein_sorted(x, y, dirs, 1)
    jval = float(sw_jax(xj, yj, dj))
    cb = float(exp_sliced_jax_host_sort(xj, yj, dj))
    pot_best = min(t["pot_p1"]["median_ms"], t["pot_p1_f64"]["median_ms"])
    return {
        "n": n,
        "d": d,
        "L": L,
        "times": t,
        "values": {
            "pot_same_directions_f64": ref,
            "host": host,
            "jax": jval,
            "exp_jax_hostsort": cb,
            "rel_diff_host_vs_pot": rel(host, ref),
            "rel_diff_jax_vs_pot": rel(jval, ref),
            "rel_diff_exp_jax_hostsort_vs_pot": rel(cb, ref),
        },
        "train_rule_ms_per_distance": t["train_rule_2pairs"]["median_ms"] / 4,
        "speedup_train_rule_vs_pot_best": pot_best / (t["train_rule_2pairs"]["median_ms"] / 4),
        "speedup_train_rule_pool_vs_pot_best": pot_best
        / (t["train_rule_pool_2pairs"]["median_ms"] / 4),
        "speedup_host_fresh_vs_pot_best": pot_best / t["host_fresh"]["median_ms"],
        "speedup_host_fresh_vs_pot_p1_f32": t["pot_p1"]["median_ms"] / t["host_fresh"]["median_ms"],
        "speedup_host_pre_vs_pot_best": pot_best / t["host_pre"]["median_ms"],
        "speedup_jax_vs_pot_best": pot_best / t["jax_pre"]["median_ms"],
        "speedup_exp_host_fresh_vs_pot_best": pot_best / t["exp_host_fresh_f32rows"]["median_ms"],
        "speedup_exp_host_pool_vs_pot_best": pot_best / t["exp_host_pool"]["median_ms"],
        "speedup_exp_jax_hostsort_vs_pot_best": pot_best / t["exp_jax_hostsort_pre"]["median_ms"],
    }


# --------------------------------------------------------------------------------------------
# Sinkhorn
# --------------------------------------------------------------------------------------------


def marginal_l1(plan, a, b) -> float:
    p = np.asarray(plan, np.float64)
    return float(np.abs(p.sum(1) - a).sum() + np.abs(p.sum(0) - b).sum())


def pot_sinkhorn(a, b, m, reg):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ot.sinkhorn2(a, b, m, reg, method="sinkhorn_log", stopThr=TOL, numItermax=MAX_ITER)


def bench_sinkhorn(n, d, fractions, *, repeats, min_time, slow_repeats, extra=False):
    x, y = make_inputs(n, d)
    m = np.asarray(ot.dist(x, y, metric="euclidean"), np.float32)
    med = float(np.median(m))
    a = np.full(n, 1.0 / n, np.float32)
    a64 = np.full(n, 1.0 / n)
    mj, xj, yj = jnp.asarray(m), jnp.asarray(x), jnp.asarray(y)
    la = jnp.log(jnp.asarray(a))
    cost_jit = jax.jit(cost_matrix_jax, static_argnames="metric")
    build = measure(
        {
            "pot_dist": lambda: ot.dist(x, y, metric="euclidean"),
            "jax_cost": lambda: cost_jit(xj, yj, metric="euclidean").block_until_ready(),
        },
        repeats=repeats,
        min_time=min_time,
    )
    out = []
    for frac in fractions:
        reg = frac * med
        # Convergence information (untimed; doubles as POT's warm-up).
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            p_plan, p_log = ot.sinkhorn(
                a, a, m, reg, method="sinkhorn_log", stopThr=TOL, numItermax=MAX_ITER, log=True
            )
            pot_once = time.perf_counter() - t0
        pot_iters = int(p_log["niter"]) + 1
        pot_conv = bool(p_log["err"][-1] < TOL)
        o = sinkhorn_log_jax(mj, la, la, reg, TOL, MAX_ITER)
        ours_iters, ours_err = int(o.iterations), float(o.error)
        ours_conv = ours_err <= TOL
        pot_val = float(np.sum(np.asarray(p_plan, np.float64) * m))
        ours_val = float(o.value)
        e = exp_sinkhorn_log_free_error(mj, la, la, reg, TOL, MAX_ITER)
        funcs = {
            "pot": lambda: pot_sinkhorn(a, a, m, reg),
            "jax": lambda: sinkhorn_log_jax(mj, la, la, reg, TOL, MAX_ITER).value.block_until_ready(),
            "jax_incl_cost": lambda: sinkhorn_distance_jax(
                xj, yj, reg, "euclidean", TOL, MAX_ITER
            ).block_until_ready(),
            "exp_jax_free_error": lambda: exp_sinkhorn_log_free_error(
                mj, la, la, reg, TOL, MAX_ITER
            )[0].block_until_ready(),
            "exp_jax_free_error_plain_lse": lambda: exp_sinkhorn_log_free_error(
                mj, la, la, reg, TOL, MAX_ITER, plain_lse=True
            )[0].block_until_ready(),
        }
        slow = pot_once > 0.3
        t = measure(
            funcs,
            repeats=slow_repeats if slow else repeats,
            min_time=min_time,
            warmup=1 if slow else 2,
        )
        row = {
            "n": n,
            "d": d,
            "reg_fraction_of_median_cost": frac,
            "reg": reg,
            "median_cost": med,
            "tol": TOL,
            "max_iter": MAX_ITER,
            "times": t,
            "cost_build": build,
            "pot_incl_cost_ms": t["pot"]["median_ms"] + build["pot_dist"]["median_ms"],
            "pot": {
                "iterations": pot_iters,
                "converged": pot_conv,
                "stop_error_l2_col": float(p_log["err"][-1]),
                "marginal_l1": marginal_l1(p_plan, a64, a64),
                "value": pot_val,
                "ms_per_iter": t["pot"]["median_ms"] / pot_iters,
            },
            "jax": {
                "iterations": ours_iters,
                "converged": ours_conv,
                "stop_error_l1_row": ours_err,
                "marginal_l1": marginal_l1(o.plan, a64, a64),
                "value": ours_val,
                "ms_per_iter": t["jax"]["median_ms"] / max(ours_iters, 1),
            },
            "exp_jax_free_error": {
                "iterations": int(e[2]),
                "value": float(e[0]),
                "rel_diff_vs_jax": rel(float(e[0]), ours_val),
                "ms_per_iter": t["exp_jax_free_error"]["median_ms"] / max(int(e[2]), 1),
            },
            "both_converged": pot_conv and ours_conv,
            "rel_diff_value": rel(ours_val, pot_val),
            "speedup_solver": t["pot"]["median_ms"] / t["jax"]["median_ms"],
            "speedup_incl_cost": (t["pot"]["median_ms"] + build["pot_dist"]["median_ms"])
            / t["jax_incl_cost"]["median_ms"],
            "speedup_per_iteration": (t["pot"]["median_ms"] / pot_iters)
            / (t["jax"]["median_ms"] / max(ours_iters, 1)),
            "speedup_exp_free_error_solver": t["pot"]["median_ms"]
            / t["exp_jax_free_error"]["median_ms"],
        }
        if extra and frac == 0.05:
            row["extra"] = sinkhorn_extras(m, a, reg, repeats=repeats, min_time=min_time,
                                           slow_repeats=slow_repeats, slow=slow)
        out.append(row)
    return out


def sinkhorn_extras(m, a, reg, *, repeats, min_time, slow_repeats, slow):
    """Profile of the target case: fixed overhead, float64, POT on float64."""
    mj = jnp.asarray(m)
    la = jnp.log(jnp.asarray(a))
    m64, a64 = m.astype(np.float64), a.astype(np.float64)

    def f64_ours():
        with jax.enable_x64(True):
            return sinkhorn_log_jax(
                jnp.asarray(m64), jnp.log(jnp.asarray(a64)), jnp.log(jnp.asarray(a64)), reg, TOL,
                MAX_ITER,
            ).value.block_until_ready()

    with jax.enable_x64(True):
        o64 = sinkhorn_log_jax(jnp.asarray(m64), jnp.log(jnp.asarray(a64)),
                               jnp.log(jnp.asarray(a64)), reg, TOL, MAX_ITER)
        it64 = int(o64.iterations)
    funcs = {
        "jax_zero_iterations_overhead": lambda: sinkhorn_log_jax(
            mj, la, la, reg, np.inf, MAX_ITER
        ).value.block_until_ready(),
        "jax_f64": f64_ours,
        "pot_f64": lambda: pot_sinkhorn(a64, a64, m64, reg),
        "jax_f32": lambda: sinkhorn_log_jax(mj, la, la, reg, TOL, MAX_ITER).value.block_until_ready(),
    }
    t = measure(funcs, repeats=slow_repeats if slow else repeats, min_time=min_time)
    return {"times": t, "jax_f64_iterations": it64}


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def fmt(ms: float) -> str:
    return f"{ms:.3f}" if ms < 10 else f"{ms:.1f}"


def sliced_table(rows) -> str:
    head = (
        "| n | d | L | POT p=1 f32 | POT p=1 f64 | POT p=2 | training rule, per distance | "
        "speedup training vs best POT | host, fresh dirs | "
        "host, fixed dirs | JAX jit | exp: host f32 rows | "
        "exp: host pool dirs | exp: JAX+host sort |\n" + "|---" * 14 + "|\n"
    )
    body = ""
    for r in rows:
        t = {k: v["median_ms"] for k, v in r["times"].items()}
        body += (
            f"| {r['n']} | {r['d']} | {r['L']} | {fmt(t['pot_p1'])} | {fmt(t['pot_p1_f64'])} | "
            f"{fmt(t['pot_p2'])} | {fmt(r['train_rule_ms_per_distance'])} | "
            f"{r['speedup_train_rule_vs_pot_best']:.1f}x | {fmt(t['host_fresh'])} | "
            f"{fmt(t['host_pre'])} | {fmt(t['jax_pre'])} | "
            f"{fmt(t['exp_host_fresh_f32rows'])} | {fmt(t['exp_host_pool'])} | "
            f"{fmt(t['exp_jax_hostsort_pre'])} |\n"
        )
    return head + body


def sinkhorn_table(rows) -> str:
    head = (
        "| n | d | reg (x median M) | POT log solver | JAX solver | speedup | POT it | JAX it | "
        "conv POT/JAX | rel diff value | POT+dist | JAX incl. cost | speedup incl. cost | "
        "speedup / iter | exp: JAX free error |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = ""
    for r in rows:
        t = {k: v["median_ms"] for k, v in r["times"].items()}
        conv = f"{'y' if r['pot']['converged'] else 'N'}/{'y' if r['jax']['converged'] else 'N'}"
        body += (
            f"| {r['n']} | {r['d']} | {r['reg']:.3g} ({r['reg_fraction_of_median_cost']}) | "
            f"{fmt(t['pot'])} | {fmt(t['jax'])} | {r['speedup_solver']:.1f}x | "
            f"{r['pot']['iterations']} | {r['jax']['iterations']} | {conv} | "
            f"{r['rel_diff_value']:.1e} | {fmt(r['pot_incl_cost_ms'])} | "
            f"{fmt(t['jax_incl_cost'])} | {r['speedup_incl_cost']:.1f}x | "
            f"{r['speedup_per_iteration']:.1f}x | {fmt(t['exp_jax_free_error'])} |\n"
        )
    return head + body


def machine_info() -> dict:
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "cpu_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "numpy": np.__version__,
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "pot": ot.__version__,
        "thread_env": {
            k: os.environ.get(k)
            for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "XLA_FLAGS")
        },
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and regs (smoke run, <30 s)")
    ap.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).resolve().parent / "results" / "ot_kernels.json",
        help="JSON output path (a .md table is written beside it)",
    )
    args = ap.parse_args(argv)
    if args.out.suffix != ".json":
        ap.error(f"--out must end in .json, got {args.out}")
    started = time.perf_counter()
    load_start = os.getloadavg()
    if args.quick:
        repeats, slow_repeats, min_time = 3, 1, 0.003
        fractions_for = lambda n: (0.05, 0.5) if n <= 256 else (0.5,)  # noqa: E731
    else:
        repeats, slow_repeats, min_time = 15, 3, 0.008
        fractions_for = lambda n: REG_FRACTIONS if n <= 256 else REG_FRACTIONS[1:]  # noqa: E731

    sliced_rows = []
    for n in SIZES:
        for d in DIMS:
            for L in PROJECTIONS:
                sliced_rows.append(bench_sliced(n, d, L, repeats=repeats, min_time=min_time))
                print(f"sliced n={n} d={d} L={L} done", file=sys.stderr, flush=True)
    sink_rows = []
    for n in SIZES:
        for d in DIMS:
            target = n == TARGET_CASE["n"] and d == TARGET_CASE["d"]
            sink_rows += bench_sinkhorn(
                n, d, fractions_for(n), repeats=repeats, min_time=min_time,
                slow_repeats=slow_repeats, extra=target,
            )
            print(f"sinkhorn n={n} d={d} done", file=sys.stderr, flush=True)

    tc = TARGET_CASE
    s_t = next(r for r in sliced_rows if (r["n"], r["d"], r["L"]) == (tc["n"], tc["d"], tc["L"]))
    k_t = [r for r in sink_rows if (r["n"], r["d"]) == (tc["n"], tc["d"]) and r["both_converged"]]
    k_best = min(k_t, key=lambda r: r["speedup_solver"]) if k_t else None
    # The reg training uses: OTConfig.sinkhorn_reg (relative to the median cost).
    train_frac = OTConfig().sinkhorn_reg
    k_train = next((r for r in k_t if r["reg_fraction_of_median_cost"] == train_frac), None)
    targets = [
        {
            "name": "sliced SW_1 as training computes it (the trainer's batched ot rule of a "
            "2-task round, fresh directions, time per distance) vs best of POT p=1 "
            "float32/float64, n=256 d=147 L=50: speedup",
            "value": round(s_t["speedup_train_rule_vs_pot_best"], 2),
            "target": SLICED_TARGET,
            "met": s_t["speedup_train_rule_vs_pot_best"] >= SLICED_TARGET,
        },
        {
            "name": "Sinkhorn sinkhorn_log_jax vs POT sinkhorn2 log solver (same float32 cost "
            f"matrix, cost build in neither), n=256 d=147, at the reg training uses "
            f"({train_frac} x median cost), both converged"
            if k_train
            else "Sinkhorn n=256 d=147: training's reg did not converge for both",
            "value": round(k_train["speedup_solver"], 2) if k_train else None,
            "target": SINKHORN_TARGET,
            "met": bool(k_train and k_train["speedup_solver"] >= SINKHORN_TARGET),
        },
    ]
    worst_sinkhorn = (
        {"reg_fraction_of_median_cost": k_best["reg_fraction_of_median_cost"],
         "speedup_solver": k_best["speedup_solver"]} if k_best else None
    )
    # Information only (the verdicts above use medians): best-repeat ratios, less hit by load.
    s_t_t = s_t["times"]
    min_ratios = {
        "sliced_target_case_speedup_from_min_times": min(
            s_t_t["pot_p1"]["min_ms"], s_t_t["pot_p1_f64"]["min_ms"]
        ) / s_t_t["host_fresh"]["min_ms"],
        "sinkhorn_target_case_speedup_from_min_times": {
            str(r["reg_fraction_of_median_cost"]): r["times"]["pot"]["min_ms"]
            / r["times"]["jax"]["min_ms"]
            for r in sink_rows if (r["n"], r["d"]) == (tc["n"], tc["d"])
        },
    }
    tables = (
        "### Sliced SW_1 (ms per call, median)\n\n" + sliced_table(sliced_rows)
        + "\n### Sinkhorn <P, M> (ms per call, median; solver on the same float32 M)\n\n"
        + sinkhorn_table(sink_rows)
    )
    extra = next((r["extra"] for r in sink_rows if "extra" in r), None)
    info = machine_info()
    result = {
        "benchmark": "ot_kernels",
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "quick": args.quick,
        "machine": info,
        "load_average_start": load_start,
        "load_average_end": os.getloadavg(),
        "settings": {
            "sizes": SIZES, "dims": DIMS, "projections": PROJECTIONS, "tol": TOL,
            "max_iter": MAX_ITER, "repeats": repeats, "slow_repeats": slow_repeats,
            "min_time_s": min_time, "inputs": "float32, x~N(0,1), y~N(0.5,1), seeded",
            "sinkhorn_cost_build": "in neither for 'solver' figures; 'incl. cost' = ot.dist + "
            "sinkhorn2 for POT, fused sinkhorn_distance_jax for ours",
            "sinkhorn_stop_rules": "POT: L2 column-marginal error < tol, checked every 10 "
            "iterations; ours: L1 row-marginal error <= tol every iteration",
            "training_sliced_variant": "host_fresh: sliced_wasserstein_sorted with "
            "random_directions(L, d, persistent Generator, float32) drawn on every call",
        },
        "sliced": sliced_rows,
        "sinkhorn": sink_rows,
        "sinkhorn_target_case_profile": extra,
        "targets": targets,
        "sinkhorn_smallest_speedup_over_converged_regs": worst_sinkhorn,
        "info_min_time_ratios": min_ratios,
        "machine_contended": max(load_start[0], os.getloadavg()[0]) > 0.5 * (os.cpu_count() or 1),
        "wall_s": round(time.perf_counter() - started, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    md = (
        f"# OT kernel benchmark\n\n{result['date']}, `{result['command']}`, "
        f"{info['platform']}, {info['cpu_count']} CPUs, numpy {info['numpy']}, jax {info['jax']} "
        f"({info['jax_backend']}), POT {info['pot']}; load average at start "
        f"{load_start[0]:.2f}. Medians of interleaved repeats. Full figures: "
        f"`{args.out.name}`.\n\n" + tables + "\n### Targets\n\n"
        + "".join(
            f"- {'MET' if t['met'] else 'NOT MET'}: {t['name']} = {t['value']} "
            f"(target >= {t['target']})\n"
            for t in targets
        )
    )
    if extra:
        et = {k: v["median_ms"] for k, v in extra["times"].items()}
        md += (
            "\n### Sinkhorn profile at the target case (n=256, d=147, reg = 0.05 x median M)\n\n"
            + "".join(f"- {k}: {fmt(v)} ms\n" for k, v in et.items())
            + f"- jax_f64 iterations: {extra['jax_f64_iterations']}\n"
        )
    args.out.with_suffix(".md").write_text(md)
    print(md)
    print(f"wrote {args.out} and {args.out.with_suffix('.md')} in {result['wall_s']} s",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
