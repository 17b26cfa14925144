"""Offline screen of OT-weight candidates on the replay buffers of finished runs (issue 18).

Run from the repository root, on the run folders of one `otshare compare` arm::

    .venv/bin/python scripts/ot_screen.py runs/protect-families-cds/runs/cds-s* \
        --out docs/results/protect-2026-12-21/ot_screen.json

For every run it loads the final replay buffers (``checkpoint.msgpack``), draws batches from them as
the trainer does (uniform with replacement: the receiver's own batch, a second own batch and the
partner's batch, for every ordered pair of tasks), and computes each candidate's weight per draw;
a pair's weight is its mean over draws. Each candidate's matrix of mean weights is scored by the
report's rank correlation with the declared groups
(:func:`otshare.experiments.report.weights.rank_correlation`), per run, then averaged over runs.
It prints a table and writes JSON. The candidates and their settings are fixed in
docs/protection.md ("An offline screen of the OT candidates"); nothing here is trained, so a
candidate's weight never feeds back into the data it is measured on (the buffers were filled by
the arm's own rule).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

from otshare.experiments.report.weights import group_matrix, rank_correlation
from otshare.sharing.ot import DISTANCES, OTConfig, ot_weight
from otshare.train import checkpoint, run_dir

BATCH = 256
REWARDED_BATCH = 64
SINKHORN_REG = 0.05  # of the own batch's median pairwise cost, as --ot.distance sinkhorn

Pair = Callable[[np.ndarray, np.ndarray, np.ndarray, np.random.Generator], tuple[float, float]]


def median_cost(x: np.ndarray) -> float:
    """Median pairwise Euclidean distance of the rows of ``x`` (the scale of a batch)."""
    import ot

    return max(float(np.median(ot.dist(x, x, metric="euclidean"))), 1e-6)


def debiased_sinkhorn_pair(own, second, shared, rng) -> tuple[float, float]:
    """The debiased Sinkhorn divergence S_eps (Feydy et al. 2019; POT's
    ``empirical_sinkhorn_divergence``) on Euclidean cost, eps = 0.05 x the own batch's median
    cost; clipped at 0 (it is >= 0 in exact arithmetic)."""
    import ot

    del rng
    reg = SINKHORN_REG * median_cost(own)
    x = own.astype(np.float64)

    def s(y):
        value = ot.bregman.empirical_sinkhorn_divergence(
            x, y.astype(np.float64), reg, metric="euclidean", numIterMax=2000, stopThr=1e-7,
            warn=False)
        return max(float(value), 0.0)

    return s(second), s(shared)


def with_reward(obs: np.ndarray, reward: np.ndarray, terminated: np.ndarray,
                scale: float) -> np.ndarray:
    """(B, F + 2) features: the flattened observation, then the stored reward and termination
    flag, each times ``scale``."""
    extra = np.stack([reward, terminated.astype(np.float64)], axis=1) * scale
    return np.concatenate([obs, extra.astype(np.float32)], axis=1)


def flat(x: np.ndarray) -> np.ndarray:
    return x.reshape(x.shape[0], -1).astype(np.float32)


def draw_rows(size: int, n: int, rng: np.random.Generator, among: np.ndarray | None = None):
    """``n`` row indices uniform with replacement over ``range(size)`` or over ``among``."""
    if among is None:
        return rng.integers(0, size, n)
    return among[rng.integers(0, len(among), n)]


def screen_run(root: Path, groups: np.ndarray, draws: int, slow_draws: int,
               seed: int) -> dict:
    """Every candidate's mean weight matrix and rank correlation on one run's buffers."""
    buffers = checkpoint.read_buffers(run_dir.RunPaths(root).checkpoint)
    data, size = buffers.data, buffers.size
    n = data.obs.shape[0]
    rng = np.random.default_rng(seed)
    sliced = DISTANCES["sliced"](OTConfig())
    exact = DISTANCES["exact"](OTConfig())  # W_1 by POT's network simplex, as --ot.distance exact
    rewarded = [np.flatnonzero(data.reward[t, :size] > 0) for t in range(n)]
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    names = ("sliced", "exact", "debiased_sinkhorn", "sliced_reward_features",
             "sliced_rewarded_rows")
    sums = {c: np.zeros((n, n)) for c in names}
    counts = {c: np.zeros((n, n)) for c in names}

    def add(name, i, j, d_self, d_share):
        sums[name][i, j] += float(ot_weight(d_self, d_share, 1.0))
        counts[name][i, j] += 1

    for r in range(draws):
        # per pair: the receiver's own and second batch (shared by its pairs, as in a round
        # with every partner) and a fresh batch of the partner's buffer
        idx = {t: (draw_rows(size, BATCH, rng), draw_rows(size, BATCH, rng)) for t in range(n)}
        sidx = [draw_rows(size, BATCH, rng) for _ in pairs]
        own = np.stack([flat(data.obs[i, idx[i][0]]) for i, _ in pairs])
        second = np.stack([flat(data.obs[i, idx[i][1]]) for i, _ in pairs])
        shared = np.stack([flat(data.obs[j, sidx[p]]) for p, (_, j) in enumerate(pairs)])
        d_self, d_share = sliced(own, second, shared, rng)
        for p, (i, j) in enumerate(pairs):
            add("sliced", i, j, d_self[p], d_share[p])
        # state-reward features, scaled by each own batch's median pairwise observation distance
        feats = []
        for p, (i, j) in enumerate(pairs):
            scale = median_cost(own[p])
            js = sidx[p]
            feats.append((
                with_reward(own[p], data.reward[i, idx[i][0]], data.terminated[i, idx[i][0]],
                            scale),
                with_reward(second[p], data.reward[i, idx[i][1]], data.terminated[i, idx[i][1]],
                            scale),
                with_reward(shared[p], data.reward[j, js], data.terminated[j, js], scale)))
        d_self, d_share = sliced(*(np.stack(f) for f in zip(*feats)), rng)
        for p, (i, j) in enumerate(pairs):
            add("sliced_reward_features", i, j, d_self[p], d_share[p])
        if all(len(rw) for rw in rewarded):
            ridx = {t: (draw_rows(size, REWARDED_BATCH, rng, rewarded[t]),
                        draw_rows(size, REWARDED_BATCH, rng, rewarded[t])) for t in range(n)}
            rs = [draw_rows(size, REWARDED_BATCH, rng, rewarded[j]) for _, j in pairs]
            d_self, d_share = sliced(
                np.stack([flat(data.obs[i, ridx[i][0]]) for i, _ in pairs]),
                np.stack([flat(data.obs[i, ridx[i][1]]) for i, _ in pairs]),
                np.stack([flat(data.obs[j, rs[p]]) for p, (_, j) in enumerate(pairs)]), rng)
            for p, (i, j) in enumerate(pairs):
                add("sliced_rewarded_rows", i, j, d_self[p], d_share[p])
        if r < slow_draws:
            for p, (i, j) in enumerate(pairs):
                d_self, d_share = exact(own[p:p + 1], second[p:p + 1], shared[p:p + 1], rng)
                add("exact", i, j, d_self[0], d_share[0])
                add("debiased_sinkhorn", i, j,
                    *debiased_sinkhorn_pair(own[p], second[p], shared[p], rng))
    group_m = group_matrix(groups)
    out = {"run": str(root), "n_tasks": n, "buffer_rows": int(size),
           "rewarded_rows": [int(len(rw)) for rw in rewarded], "candidates": {}}
    for name in names:
        with np.errstate(invalid="ignore"):
            m = sums[name] / counts[name]
        np.fill_diagonal(m, np.nan)
        with warnings.catch_warnings():  # a candidate with no draws: all NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            row_max = np.nanmax(m, axis=1, keepdims=True)
        normalised = m / np.where(row_max > 0, row_max, 1.0)
        out["candidates"][name] = {
            "draws": int(counts[name][0, 1]),
            "matrix": [[None if np.isnan(v) else float(v) for v in row] for row in m],
            "rank_correlation": rank_correlation(m, group_m),
            "rank_correlation_row_normalised": rank_correlation(normalised, group_m),
        }
    return out


def group_ids(run: Path) -> np.ndarray:
    """The declared group of every task of the run (from its config), each task its own if none."""
    config = json.loads((run / "config.json").read_text())
    tasks = config.get("tasks") or []
    groups = config.get("groups") or []
    ids = np.arange(len(tasks))
    for g, members in enumerate(groups):
        for t in str(members).split("+"):
            ids[int(t)] = len(tasks) + g
    return ids


def run_seed(run: Path) -> int:
    """The screen's random seed for a run: the run's own seed (from its config), so that a run
    screened alone or among others draws the same batches."""
    return int(json.loads((run / "config.json").read_text()).get("seed", 0))


def parse_groups(text: str) -> np.ndarray:
    """``"0+1,2+3"`` -> the group id of every task, ``[0, 0, 1, 1]``."""
    members = [list(map(int, g.split("+"))) for g in text.split(",")]
    ids = np.zeros(sum(map(len, members)), int)
    for g, m in enumerate(members):
        ids[m] = g
    return ids


def summarise(results: list[dict]) -> dict:
    """Every candidate's rank correlations averaged over runs; prints them as a table."""
    summary = {}
    print("\n| candidate | rank correlation (ratio) | (row-normalised) | per run (ratio) "
          "| per run (row-normalised) |")
    print("|---|---|---|---|---|")
    for name in results[0]["candidates"]:
        rc = [r["candidates"][name]["rank_correlation"] for r in results]
        rn = [r["candidates"][name]["rank_correlation_row_normalised"] for r in results]
        summary[name] = {"rank_correlation": float(np.nanmean(rc)),
                         "rank_correlation_row_normalised": float(np.nanmean(rn)),
                         "per_run": rc, "per_run_row_normalised": rn}
        print(f"| {name} | {np.nanmean(rc):.3f} | {np.nanmean(rn):.3f} | "
              f"{', '.join(f'{v:.2f}' for v in rc)} | {', '.join(f'{v:.2f}' for v in rn)} |")
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path,
                        help="finished run folders of one arm (or, with --combine, JSON files "
                             "this script wrote)")
    parser.add_argument("--draws", type=int, default=50, help="draws per pair (sliced candidates)")
    parser.add_argument("--slow-draws", type=int, default=20,
                        help="draws per pair for exact W_1 and the debiased Sinkhorn divergence")
    parser.add_argument("--groups", default=None,
                        help="declared groups, e.g. 0+1,2+3 (default: from each run's config)")
    parser.add_argument("--combine", action="store_true",
                        help="the inputs are this script's JSON outputs: summarise their runs "
                             "together (each run's batches depend only on its own seed)")
    parser.add_argument("--out", type=Path, required=True, help="JSON to write")
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    results = []
    for k, run in enumerate(args.runs):
        if args.combine:
            results += json.loads(run.read_text())["runs"]
            continue
        if not run_dir.RunPaths(run).checkpoint.exists():
            print(f"ot_screen: {run} has no checkpoint.msgpack; give finished run folders",
                  file=sys.stderr)
            return 2
        ids = parse_groups(args.groups) if args.groups else group_ids(run)
        print(f"[{k + 1}/{len(args.runs)}] {run}", flush=True)
        results.append(screen_run(run, ids, args.draws, args.slow_draws, seed=run_seed(run)))
    summary = summarise(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"command": " ".join(["python", "scripts/ot_screen.py"] + argv),
                                    "summary": summary, "runs": results}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
