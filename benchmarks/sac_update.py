"""Our jitted discrete-SAC update against a PyTorch-eager reference and against its FLOP floor (issue 5).

Run from the repository root::

    .venv/bin/python benchmarks/sac_update.py            # full run, about 2-3 minutes on 2 cores
    .venv/bin/python benchmarks/sac_update.py --quick    # smoke run, under 1 minute

It prints a table and writes ``benchmarks/results/sac_update.json`` (all figures, machine, versions,
thread settings, load average, date, command, targets).

What is compared
----------------
* **ours**: ``otshare.agents.sac.update`` (jitted), default ``SACConfig`` (flat encoder, hidden
  (64, 64), Adam 2e-3, tau 0.05, autotuned alpha), batch 256 of MiniGrid ``7 x 7 x 3`` uint8
  observations, 3 actions, weight 1; inputs already on the device, ``block_until_ready`` at the end
  of every timed block. Also timed, for information: the same call fed NumPy batches (what the
  trainer passes) and the vmapped update of the trainer (``otshare.train.steps.replay_steps(sac).self_step``) per
  agent-update at 2 and 6 tasks.
* **torch**: :class:`TorchSAC` below, a CleanRL-style (``sac_atari.py``) PyTorch-eager
  implementation of *exactly* the same update: the same networks (uint8 image -> float32 times the
  per-channel scale ``(1/10, 1/5, 1/2)`` of ``otshare.agents.networks.MINIGRID_CHANNEL_MAX`` ->
  flatten 147 -> 64 -> ReLU -> 64 -> ReLU -> 3), the same losses in the same order (critics on the
  soft target with an exact expectation over actions, actor against the updated critics,
  temperature on the pre-step policy, Polyak tau 0.05), Adam with the same step sizes and epsilon,
  and the same metrics. It is initialised from our parameters and checked against ours after a few
  updates on the same batches (``equivalence`` in the JSON: max abs difference of every parameter).
  It does not sample actions inside the update (neither does ours: the expectation is exact) and
  omits our all-zero-weight guard (a select over the state, a no-op at weight 1). Two variants:
  torch's CPU default Adam (``foreach=False``, a loop over parameters) and ``foreach=True``; the
  target ratio uses the faster one.

Threads: in the main process JAX/XLA uses its default intra-op pool, one thread per core
(``os.cpu_count()``), and ``torch.set_num_threads(os.cpu_count())``, so both may use every core.
The full run also repeats the comparison in a child process with one thread each
(``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1``,
``torch.set_num_threads(1)``): the setting of one of two worker processes on this machine.

FLOP floor
----------
With layer widths ``d_0 = 147, d_1 = 64, d_2 = 64, d_3 = 3`` (``A = 3`` actions) and batch ``B``,
one forward pass of one network costs ``F = 2 B S`` FLOPs with ``S = sum_l d_{l-1} d_l`` (= 13696),
and its backward pass ``2 B S`` (weight gradients) plus ``2 B S'`` (input gradients of every layer but
the first, whose input is data; ``S' = S - d_0 d_1`` = 4288). The update runs 8 forward passes
(actor, target critic 1 and 2 at ``s'``; critic 1 and 2 at ``s`` in the critic loss; updated critic 1
and 2 at ``s`` for the actor loss; actor at ``s``) and 3 backward passes (critic 1, critic 2, actor):

    FLOPs = 2 B (8 S + 3 (S + S')) = 2 * 256 * 163520 = 83.7 MFLOP per update

(elementwise work, Adam and Polyak on 41.5k parameters, about 0.5 MFLOP, is left out). The floor
is that count over the single-core float32 matrix-multiply rate measured in the same run, in a child
process pinned to one thread (``OPENBLAS_NUM_THREADS=1`` and the XLA flags above). Two rates:

* **floor (update's GEMM shapes)**, the target: the sum, over the 3 x 11 = 33 matrix products of
  the update, of the time NumPy (OpenBLAS, one thread) takes for a product of that exact shape
  (forward ``(B, d_in) @ (d_in, d_out)``, weight gradient ``(d_in, B) @ (B, d_out)``, input
  gradient ``(B, d_out) @ (d_out, d_in)``), best of the repeats. This is what the update's
  matmuls alone cost at BLAS speed on one core.
* **floor (peak GEMM)**, for reference: FLOPs over the best of NumPy's and JAX's rate on a
  1024 x 1024 x 1024 product on one thread (the machine's practical single-core peak).

Timing: two warm-up calls (compilation), calls per repeat calibrated to at least ``min_time``,
repeats of all variants *interleaved* in a fresh random order each repeat, median over repeats of the
mean time per call; ratios are medians of within-repeat ratios (paired, so load from other processes
on this shared machine hits both alike). ``os.getloadavg()`` is recorded before and after.

Targets: ours at least 3x faster than the torch reference (same process, same threads), and ours
within 2x of the FLOP floor.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

ONE_THREAD_XLA = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"

B = 256
OBS_SHAPE = (7, 7, 3)
N_ACTIONS = 3
SPEEDUP_TARGET = 3.0
FLOOR_TARGET = 2.0


# --------------------------------------------------------------------------- FLOP model
def layer_widths(hidden=(64, 64), obs_dim=147, n_actions=N_ACTIONS) -> list[int]:
    return [obs_dim, *hidden, n_actions]


def gemm_shapes(batch: int = B, hidden=(64, 64)) -> list[tuple[int, int, int, int]]:
    """``(m, k, n, count)`` of every matrix product of one update: ``(m, k) @ (k, n)``, ``count`` times."""
    d = layer_widths(hidden)
    shapes = []
    for l in range(1, len(d)):
        din, dout = d[l - 1], d[l]
        shapes.append((batch, din, dout, 8))  # forward: 8 network passes
        shapes.append((din, batch, dout, 3))  # weight gradient: 3 backward passes
        if l > 1:
            shapes.append((batch, dout, din, 3))  # input gradient (not for the data layer)
    return shapes


def update_flops(batch: int = B, hidden=(64, 64)) -> int:
    """``2 B (8 S + 3 (S + S'))``, see the module docstring."""
    return sum(2 * m * k * n * c for m, k, n, c in gemm_shapes(batch, hidden))


# --------------------------------------------------------------------------- helpers
def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def _version(pkg: str):
    try:
        return version(pkg)
    except PackageNotFoundError:
        return None


def machine() -> dict:
    return {
        "platform": platform.platform(),
        "processor": cpu_model(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "versions": {p: _version(p) for p in ("jax", "jaxlib", "flax", "optax", "numpy", "torch")},
        "env": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                              "XLA_FLAGS")},
    }


def result_header(name: str, command: str, quick: bool) -> dict:
    """The fields every benchmark JSON starts with: name, UTC date, machine, command, quick."""
    return {
        "benchmark": name,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine(),
        "command": command + (" --quick" if quick else ""),
        "quick": quick,
    }


def write_result(path: Path, result: dict) -> None:
    """Write a benchmark's JSON (creating its folder) and say where."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")


def calibrate(fn, min_time: float) -> int:
    """Calls per repeat so that one repeat takes at least ``min_time`` seconds."""
    n = 1
    while True:
        t = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t
        if dt >= min_time:
            return n
        n = max(n * 2, int(n * min_time / max(dt, 1e-9) * 1.2))


def interleaved(fns: dict, repeats: int, min_time: float, seed: int = 0) -> dict[str, list[float]]:
    """Seconds per call of every callable, ``repeats`` times, interleaved in random order."""
    import numpy as np

    for fn in fns.values():  # warm-up (compile)
        fn()
        fn()
    counts = {name: calibrate(fn, min_time) for name, fn in fns.items()}
    rng = np.random.default_rng(seed)
    names = list(fns)
    samples = {name: [] for name in names}
    for _ in range(repeats):
        for i in rng.permutation(len(names)):
            name = names[i]
            fn, n = fns[name], counts[name]
            t = time.perf_counter()
            for _ in range(n):
                fn()
            samples[name].append((time.perf_counter() - t) / n)
    return samples


# --------------------------------------------------------------------------- the PyTorch reference
def make_torch_sac(jax_state, foreach: bool):
    """A CleanRL-style discrete SAC in PyTorch eager with our initial parameters (see docstring)."""
    import numpy as np
    import torch
    from torch import nn

    from otshare.agents import sac as jsac
    from otshare.agents.networks import MINIGRID_CHANNEL_MAX

    config = jax_state.config

    class Network(nn.Module):
        """uint8 (B, 7, 7, 3) -> float * channel scale -> flatten -> MLP (ReLU) -> (B, A)."""

        def __init__(self, params):
            super().__init__()
            self.register_buffer("scale", torch.tensor([1.0 / m for m in MINIGRID_CHANNEL_MAX]))
            dense = params["params"]["MLP_0"]
            layers = []
            for i in range(len(dense)):
                kernel = np.asarray(dense[f"Dense_{i}"]["kernel"])
                lin = nn.Linear(*kernel.shape)
                with torch.no_grad():
                    lin.weight.copy_(torch.from_numpy(kernel.T.copy()))
                    lin.bias.copy_(torch.from_numpy(np.array(dense[f"Dense_{i}"]["bias"])))
                layers.append(lin)
                if i < len(dense) - 1:
                    layers.append(nn.ReLU())
            self.net = nn.Sequential(*layers)

        def forward(self, x):
            x = x.float() * self.scale
            return self.net(x.flatten(1))

    class TorchSAC:
        def __init__(self):
            self.actor = Network(jax_state.actor_params)
            self.qf1 = Network(jax_state.qf1_params)
            self.qf2 = Network(jax_state.qf2_params)
            self.qf1_target = Network(jax_state.qf1_target_params)
            self.qf2_target = Network(jax_state.qf2_target_params)
            self.log_alpha = torch.tensor(float(jax_state.log_alpha), requires_grad=True)
            self.target_entropy = jsac.target_entropy(config, N_ACTIONS)
            self.gamma, self.tau = config.gamma, config.tau
            self.q_optimizer = torch.optim.Adam(
                list(self.qf1.parameters()) + list(self.qf2.parameters()),
                lr=config.q_lr, eps=config.adam_eps, foreach=foreach)
            self.actor_optimizer = torch.optim.Adam(
                self.actor.parameters(), lr=config.policy_lr, eps=config.adam_eps, foreach=foreach)
            self.a_optimizer = torch.optim.Adam(
                [self.log_alpha], lr=config.alpha_lr, eps=config.adam_eps, foreach=foreach)

        def update(self, obs, actions, rewards, next_obs, terminated, weight):
            alpha = self.log_alpha.detach().exp()
            # 1. soft target (exact expectation over actions)
            with torch.no_grad():
                next_logits = self.actor(next_obs)
                next_probs = torch.softmax(next_logits, -1)
                next_log_pi = torch.log_softmax(next_logits, -1)
                qf1_next_target = self.qf1_target(next_obs)
                qf2_next_target = self.qf2_target(next_obs)
                min_qf_next_target = (next_probs * (
                    torch.min(qf1_next_target, qf2_next_target) - alpha * next_log_pi)).sum(-1)
                next_q_value = rewards + (1 - terminated) * self.gamma * min_qf_next_target
            # 2. twin critics
            qf1_a_values = self.qf1(obs).gather(1, actions[:, None]).squeeze(1)
            qf2_a_values = self.qf2(obs).gather(1, actions[:, None]).squeeze(1)
            qf1_loss = (weight * (qf1_a_values - next_q_value) ** 2).mean()
            qf2_loss = (weight * (qf2_a_values - next_q_value) ** 2).mean()
            qf_loss = qf1_loss + qf2_loss
            self.q_optimizer.zero_grad()
            qf_loss.backward()
            self.q_optimizer.step()
            # 3. actor against the updated critics
            logits = self.actor(obs)
            probs, log_pi = torch.softmax(logits, -1), torch.log_softmax(logits, -1)
            with torch.no_grad():
                q1_s, q2_s = self.qf1(obs), self.qf2(obs)
                min_qf_values = torch.min(q1_s, q2_s)
            actor_loss = (weight * (probs * (alpha * log_pi - min_qf_values)).sum(-1)).mean()
            self.actor_optimizer.zero_grad()
            actor_loss.backward()
            self.actor_optimizer.step()
            # 4. temperature on the pre-step policy
            alpha_loss = (weight * (probs.detach() * (
                -self.log_alpha.exp() * (log_pi.detach() + self.target_entropy))).sum(-1)).mean()
            self.a_optimizer.zero_grad()
            alpha_loss.backward()
            self.a_optimizer.step()
            # 5. Polyak target
            with torch.no_grad():
                for net, target in ((self.qf1, self.qf1_target), (self.qf2, self.qf2_target)):
                    for p, tp in zip(net.parameters(), target.parameters()):
                        tp.mul_(1 - self.tau).add_(p, alpha=self.tau)
                entropy = -(probs * log_pi).sum(-1).mean()
                q1_mean = q1_s.gather(1, actions[:, None]).mean()
            return {"qf1_loss": qf1_loss.detach(), "qf2_loss": qf2_loss.detach(),
                    "actor_loss": actor_loss.detach(), "alpha_loss": alpha_loss.detach(),
                    "alpha": alpha, "entropy": entropy, "qf1_values": q1_mean}

        def params(self) -> dict:
            out = {}
            for name in ("actor", "qf1", "qf2", "qf1_target", "qf2_target"):
                lins = [m for m in getattr(self, name).net if isinstance(m, torch.nn.Linear)]
                for i, lin in enumerate(lins):
                    out[f"{name}/Dense_{i}/kernel"] = lin.weight.detach().numpy().T
                    out[f"{name}/Dense_{i}/bias"] = lin.bias.detach().numpy()
            out["log_alpha"] = self.log_alpha.detach().numpy()
            return out

    return TorchSAC()


def jax_params(state) -> dict:
    import numpy as np

    out = {}
    for name in ("actor", "qf1", "qf2", "qf1_target", "qf2_target"):
        dense = getattr(state, f"{name}_params")["params"]["MLP_0"]
        for i in range(len(dense)):
            out[f"{name}/Dense_{i}/kernel"] = np.asarray(dense[f"Dense_{i}"]["kernel"])
            out[f"{name}/Dense_{i}/bias"] = np.asarray(dense[f"Dense_{i}"]["bias"])
    out["log_alpha"] = np.asarray(state.log_alpha)
    return out


# --------------------------------------------------------------------------- one-thread GEMM rates
def gemm_rates(quick: bool) -> dict:
    """Single-thread float32 GEMM: seconds per product of each update shape (NumPy) and peak rates.

    Meant to run in a child process started with one thread (see :func:`run_child`).
    """
    import numpy as np

    import jax
    import jax.numpy as jnp

    def best_time(fn, n, reps):
        fn()
        best = float("inf")
        for _ in range(reps):
            t = time.perf_counter()
            for _ in range(n):
                fn()
            best = min(best, (time.perf_counter() - t) / n)
        return best

    rng = np.random.default_rng(0)
    reps = 3 if quick else 7
    shapes = []
    for m, k, n, count in gemm_shapes():
        a = rng.standard_normal((m, k), dtype=np.float32)
        b = rng.standard_normal((k, n), dtype=np.float32)
        t = best_time(lambda: a @ b, 300 if quick else 1000, reps)
        shapes.append({"m": m, "k": k, "n": n, "count": count, "numpy_s": t,
                       "numpy_gflops": 2 * m * k * n / t / 1e9})
    big = 1024
    a = rng.standard_normal((big, big), dtype=np.float32)
    b = rng.standard_normal((big, big), dtype=np.float32)
    ja, jb = jnp.asarray(a), jnp.asarray(b)
    mm = jax.jit(jnp.matmul)
    t_np = best_time(lambda: a @ b, 5 if quick else 20, reps)
    t_jax = best_time(lambda: mm(ja, jb).block_until_ready(), 5 if quick else 20, reps)
    return {
        "shapes": shapes,
        "peak_numpy_gflops": 2 * big**3 / t_np / 1e9,
        "peak_jax_gflops": 2 * big**3 / t_jax / 1e9,
        "threads": {"OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
                    "XLA_FLAGS": os.environ.get("XLA_FLAGS")},
    }


def run_child(mode: str, quick: bool) -> dict:
    """Run this script in a child process with one thread for JAX, OpenBLAS and torch."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               XLA_FLAGS=ONE_THREAD_XLA)
    cmd = [sys.executable, __file__, "--child", mode] + (["--quick"] if quick else [])
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------- the comparison
def compare(quick: bool, threads: int, include_vmap: bool) -> dict:
    import numpy as np

    import jax
    import jax.numpy as jnp

    from otshare.agents import sac
    from otshare.agents.networks import EnvSpec, MINIGRID_CHANNEL_MAX

    try:
        import torch
    except ImportError:  # the bench extra is missing: still measure ours and the floor
        torch = None
    if torch is not None:
        torch.set_num_threads(threads)

    spec = EnvSpec(OBS_SHAPE, N_ACTIONS, "image", tuple(1.0 / m for m in MINIGRID_CHANNEL_MAX))
    config = sac.SACConfig()
    state0 = sac.init(jax.random.PRNGKey(0), spec, config)
    rng = np.random.default_rng(0)

    def np_batch(n_tasks=None):
        lead = (B,) if n_tasks is None else (n_tasks, B)
        return (rng.integers(0, 6, lead + OBS_SHAPE, dtype=np.uint8),
                rng.integers(0, N_ACTIONS, lead).astype(np.int32),
                (rng.random(lead) < 0.05).astype(np.float32),
                rng.integers(0, 6, lead + OBS_SHAPE, dtype=np.uint8),
                (rng.random(lead) < 0.05).astype(np.float32))

    batches_np = [np_batch() for _ in range(4)]
    batches_jax = [sac.Batch(*map(jnp.asarray, b)) for b in batches_np]
    weight_np = np.ones(B, np.float32)
    weight = jnp.asarray(weight_np)
    key = jax.random.PRNGKey(1)

    # ---- equivalence: a few updates from the same parameters on the same batches
    equivalence = None
    if torch is not None:
        ref = make_torch_sac(state0, foreach=False)
        st = state0
        tb = [tuple(torch.from_numpy(x) for x in b) for b in batches_np]
        tw = torch.from_numpy(weight_np)
        diffs_metrics = {}
        for i in range(4):
            st, m = sac.update(st, batches_jax[i], weight, key)
            o, a, r, no, d = tb[i]
            tm = ref.update(o, a.long(), r, no, d, tw)
            for name, v in tm.items():
                diffs_metrics[name] = max(diffs_metrics.get(name, 0.0),
                                          abs(float(v) - float(m[name])))
        pj, pt = jax_params(st), ref.params()
        diffs = {k: float(np.max(np.abs(pj[k] - pt[k]))) for k in pj}
        scale = max(float(np.max(np.abs(v))) for v in pj.values())
        equivalence = {
            "updates": 4,
            "max_abs_param_diff": max(diffs.values()),
            "max_abs_metric_diff": max(diffs_metrics.values()),
            "largest_param": scale,
            "per_param": diffs,
            "per_metric": diffs_metrics,
            "ok": max(diffs.values()) < 1e-4 and max(diffs_metrics.values()) < 1e-4,
        }

    # ---- timed variants (each keeps its own state going, as training does)
    fns = {}
    holder = {"ours": state0, "ours_np": state0}
    counter = [0]

    def ours():
        s, _ = sac.update(holder["ours"], batches_jax[counter[0] % 4], weight, key)
        counter[0] += 1
        holder["ours"] = s
        jax.block_until_ready(s)

    def ours_np():
        s, _ = sac.update(holder["ours_np"], sac.Batch(*batches_np[counter[0] % 4]), weight_np, key)
        counter[0] += 1
        holder["ours_np"] = s
        jax.block_until_ready(s)

    fns["ours: sac.update (jit), device batch"] = ours
    fns["ours: sac.update (jit), NumPy batch"] = ours_np
    if torch is not None:
        for foreach in (False, True):
            ref = make_torch_sac(state0, foreach=foreach)
            tb = [(torch.from_numpy(b[0]), torch.from_numpy(b[1]).long(), torch.from_numpy(b[2]),
                   torch.from_numpy(b[3]), torch.from_numpy(b[4])) for b in batches_np]
            tw = torch.from_numpy(weight_np)

            def torch_fn(ref=ref, tb=tb, tw=tw):
                ref.update(*tb[counter[0] % 4], tw)
                counter[0] += 1

            fns[f"torch eager (CleanRL-style), Adam foreach={foreach}"] = torch_fn
    per_call_updates = {name: 1 for name in fns}
    if include_vmap:
        from otshare.train import steps as rnd

        self_step = rnd.replay_steps(sac).self_step

        for n in (2, 6):
            vstate = {"s": rnd.stack([sac.init(jax.random.PRNGKey(i), spec, config)
                                        for i in range(n)]), "k": key}
            vb = [sac.Batch(*map(jnp.asarray, np_batch(n))) for _ in range(2)]

            def vfn(vstate=vstate, vb=vb):
                s, _, k = self_step(vstate["s"], vb[counter[0] % 2], vstate["k"])
                counter[0] += 1
                vstate["s"], vstate["k"] = s, k
                jax.block_until_ready(s)

            name = f"ours: trainer's vmapped self_step, {n} tasks (per agent-update)"
            fns[name] = vfn
            per_call_updates[name] = n
    repeats = 5 if quick else 21
    min_time = 0.1 if quick else 0.25
    load_before = os.getloadavg()
    samples = interleaved(fns, repeats, min_time)
    load_after = os.getloadavg()
    samples = {k: [t / per_call_updates[k] for t in v] for k, v in samples.items()}
    ours_name = "ours: sac.update (jit), device batch"
    rows = []
    for name, ts in samples.items():
        ratio = [t / o for t, o in zip(ts, samples[ours_name])]
        rows.append({"name": name, "median_ms": 1e3 * float(np.median(ts)),
                     "min_ms": 1e3 * float(np.min(ts)), "max_ms": 1e3 * float(np.max(ts)),
                     "ratio_to_ours": float(np.median(ratio))})
    return {
        "threads": threads,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "torch_threads": torch.get_num_threads() if torch is not None else None,
        "repeats": repeats,
        "min_time_s": min_time,
        "loadavg_before": load_before,
        "loadavg_after": load_after,
        "rows": rows,
        "equivalence": equivalence,
        "torch_available": torch is not None,
    }


def summarise(cmp: dict) -> tuple[float | None, str | None]:
    torch_rows = [r for r in cmp["rows"] if r["name"].startswith("torch")]
    if not torch_rows:
        return None, None
    best = min(torch_rows, key=lambda r: r["median_ms"])
    return best["ratio_to_ours"], best["name"]


def vmapped_targets(cmp: dict, floor: dict) -> list[dict]:
    """The same two targets for the trainer's vmapped update (per agent-update), where timed."""
    torch_rows = [r for r in cmp["rows"] if r["name"].startswith("torch")]
    out = []
    for r in cmp["rows"]:
        if "_self_step" not in r["name"]:
            continue
        tasks = r["name"].split(", ")[1].split(" (")[0]
        if torch_rows:
            best = min(t["median_ms"] for t in torch_rows)
            v = best / r["median_ms"]
            out.append({"name": f"torch reference time / trainer's vmapped update per agent-update "
                                f"({tasks}, {cmp['threads']} threads)",
                        "value": v, "target": SPEEDUP_TARGET, "met": v >= SPEEDUP_TARGET})
        v = r["median_ms"] / floor["floor_update_shapes_ms"]
        out.append({"name": f"trainer's vmapped update per agent-update ({tasks}) / FLOP floor "
                            "(update's GEMM shapes)",
                    "value": v, "target": FLOOR_TARGET, "met": v <= FLOOR_TARGET})
    return out


def run(quick: bool) -> dict:
    threads = os.cpu_count() or 1
    gemm = run_child("gemm", quick)
    main_cmp = compare(quick, threads, include_vmap=not quick)
    one_thread = None if quick else run_child("compare", quick)
    gemm2 = run_child("gemm", quick)  # again, after: take the best of both (load varies)
    for s1, s2 in zip(gemm["shapes"], gemm2["shapes"]):
        s1["numpy_s"] = min(s1["numpy_s"], s2["numpy_s"])
        s1["numpy_gflops"] = 2 * s1["m"] * s1["k"] * s1["n"] / s1["numpy_s"] / 1e9
    gemm["peak_numpy_gflops"] = max(gemm["peak_numpy_gflops"], gemm2["peak_numpy_gflops"])
    gemm["peak_jax_gflops"] = max(gemm["peak_jax_gflops"], gemm2["peak_jax_gflops"])

    flops = update_flops()
    floor_shapes_s = sum(s["numpy_s"] * s["count"] for s in gemm["shapes"])
    peak = max(gemm["peak_numpy_gflops"], gemm["peak_jax_gflops"])
    floor_peak_s = flops / (peak * 1e9)
    ours_ms = next(r["median_ms"] for r in main_cmp["rows"] if r["name"].startswith("ours: sac"))
    floor = {
        "flops_per_update": flops,
        "formula": "2 B (8 S + 3 (S + S')), S = sum_l d_{l-1} d_l, S' = S - d_0 d_1; "
                   "d = (147, 64, 64, 3), B = 256",
        "gemm_shapes": gemm["shapes"],
        "floor_update_shapes_ms": 1e3 * floor_shapes_s,
        "effective_gflops_update_shapes": flops / floor_shapes_s / 1e9,
        "peak_1thread_gflops_numpy": gemm["peak_numpy_gflops"],
        "peak_1thread_gflops_jax": gemm["peak_jax_gflops"],
        "floor_peak_ms": 1e3 * floor_peak_s,
        "ours_ms": ours_ms,
        "ours_over_floor_update_shapes": ours_ms / (1e3 * floor_shapes_s),
        "ours_over_floor_peak": ours_ms / (1e3 * floor_peak_s),
        "ours_gflops": flops / (ours_ms * 1e-3) / 1e9,
        "gemm_threads": gemm["threads"],
    }
    targets = []
    speedup, vs = summarise(main_cmp)
    if speedup is not None:
        targets.append({"name": f"torch reference time / ours ({threads} threads each; vs {vs})",
                        "value": speedup, "target": SPEEDUP_TARGET, "met": speedup >= SPEEDUP_TARGET})
    if one_thread is not None:
        s1, vs1 = summarise(one_thread)
        if s1 is not None:
            targets.append({"name": f"torch reference time / ours (1 thread each; vs {vs1})",
                            "value": s1, "target": SPEEDUP_TARGET, "met": s1 >= SPEEDUP_TARGET})
    targets.append({"name": "ours / FLOP floor (update's GEMM shapes, NumPy 1 thread)",
                    "value": floor["ours_over_floor_update_shapes"], "target": FLOOR_TARGET,
                    "met": floor["ours_over_floor_update_shapes"] <= FLOOR_TARGET})
    targets += vmapped_targets(main_cmp, floor)
    return {
        **result_header("sac_update", "python benchmarks/sac_update.py", quick),
        "batch_size": B,
        "obs_shape": OBS_SHAPE,
        "n_actions": N_ACTIONS,
        "threads_note": "main: JAX default intra-op pool (one thread per core) and "
                        "torch.set_num_threads(os.cpu_count()); one_thread: child process with "
                        f"XLA_FLAGS='{ONE_THREAD_XLA}' and torch.set_num_threads(1)",
        "main": main_cmp,
        "one_thread": one_thread,
        "floor": floor,
        "targets": targets,
    }


def print_table(res: dict) -> None:
    print(f"discrete-SAC update, batch {res['batch_size']}, obs {res['obs_shape']} uint8, "
          f"{res['n_actions']} actions ({res['date']})")
    for key in ("main", "one_thread"):
        cmp = res[key]
        if cmp is None:
            continue
        print(f"\n[{cmp['threads']} thread(s); loadavg {cmp['loadavg_before'][0]:.2f} -> "
              f"{cmp['loadavg_after'][0]:.2f}; median of {cmp['repeats']} interleaved repeats]")
        print(f"| {'variant':68s} | {'ms/update':>9s} | {'min':>6s} | {'max':>6s} | {'x ours':>6s} |")
        print(f"|{'-' * 70}|{'-' * 11}|{'-' * 8}|{'-' * 8}|{'-' * 8}|")
        for r in cmp["rows"]:
            print(f"| {r['name']:68s} | {r['median_ms']:9.3f} | {r['min_ms']:6.3f} | "
                  f"{r['max_ms']:6.3f} | {r['ratio_to_ours']:6.2f} |")
        eq = cmp["equivalence"]
        if eq:
            print(f"equivalence after {eq['updates']} updates: max |param diff| "
                  f"{eq['max_abs_param_diff']:.2e}, max |metric diff| {eq['max_abs_metric_diff']:.2e}"
                  f" -> {'ok' if eq['ok'] else 'MISMATCH'}")
    f = res["floor"]
    print(f"\nFLOP floor: {f['flops_per_update'] / 1e6:.1f} MFLOP/update ({f['formula']})")
    print(f"  floor at the update's GEMM shapes (NumPy, 1 thread): {f['floor_update_shapes_ms']:.3f} ms "
          f"({f['effective_gflops_update_shapes']:.0f} GFLOP/s); ours / floor = "
          f"{f['ours_over_floor_update_shapes']:.2f}")
    print(f"  floor at peak 1-thread GEMM (1024^3: NumPy {f['peak_1thread_gflops_numpy']:.0f}, JAX "
          f"{f['peak_1thread_gflops_jax']:.0f} GFLOP/s): {f['floor_peak_ms']:.3f} ms; ours / floor = "
          f"{f['ours_over_floor_peak']:.2f}; ours runs at {f['ours_gflops']:.0f} GFLOP/s")
    print("\ntargets:")
    for t in res["targets"]:
        print(f"  {'MET ' if t['met'] else 'MISS'} {t['name']}: {t['value']:.2f} (target {t['target']})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke run (< 1 min)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/sac_update.json"))
    parser.add_argument("--child", choices=("gemm", "compare"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child == "gemm":
        print(json.dumps(gemm_rates(args.quick)))
        return
    if args.child == "compare":
        print(json.dumps(compare(args.quick, 1, include_vmap=False)))
        return
    res = run(args.quick)
    print_table(res)
    write_result(args.out, res)


if __name__ == "__main__":
    main()
