"""Golden runs: the values a tiny run of every rule and learner writes, committed, compared bit
for bit.

A refactor of the trainer must not change what a run computes. Each case below trains a tiny
config and compares every value of its ``metrics.csv`` and ``sharing.csv`` (timings excepted)
with ``tests/train/golden/<case>.json``, written on the day the case was added. A difference in
any digit fails. When a change is *meant* to change a run's numbers, regenerate and say in the
commit which rows changed and why::

    .venv/bin/python tests/train/test_golden.py     # rewrites tests/train/golden/<this cpu>/*.json

The values depend on the XLA build and the CPU's instruction set (XLA compiles for the host:
the same run on an AVX-512 Intel Xeon and on an AVX2 AMD EPYC differs from the 6th digit of the
first losses on, and a sampled action flips within 320 steps). So the files are kept per CPU,
in ``golden/<cpu>/`` with ``<cpu>`` = the vendor and SIMD flags (:func:`cpu_name`); the first
set, written on an Intel Xeon whose flags were not recorded, is ``golden/GenuineIntel/`` and
serves any Intel CPU without a set of its own. On a CPU with no set, or another JAX version,
the test is skipped rather than failed. A new CPU's set must be written from a commit whose
numbers are trusted (``git stash`` the change first), never from the change under test.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import pytest

GOLDEN_ROOT = Path(__file__).parent / "golden"
SIMD_FLAGS = ("avx", "avx2", "fma", "avx512f", "avx512bw", "avx512dq", "avx512vl", "avx512_bf16",
              "avx512_fp16", "avx512_vnni", "avx_vnni", "amx_tile")
"""The /proc/cpuinfo flags that change what XLA's CPU backend compiles."""


def cpu_name() -> str:
    """``<vendor>-<SIMD flags>`` of this machine, e.g. ``AuthenticAMD-avx-avx2-fma``."""
    vendor, flags = "unknown", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "vendor_id":
                vendor = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
                break
    except OSError:
        pass
    return "-".join([vendor] + [f for f in SIMD_FLAGS if f in flags])


def golden_dir() -> Path | None:
    """This CPU's golden set: its own, else its vendor's (module docstring), else None."""
    name = cpu_name()
    for candidate in (name, name.split("-")[0]):
        if (GOLDEN_ROOT / candidate).is_dir():
            return GOLDEN_ROOT / candidate
    return None
# Columns renamed since the golden files were written: new name -> name in the files.
RENAMED: dict[str, str] = {}


def _cases():
    from otshare.agents.config import PPOConfig, SACConfig
    from otshare.config import TrainConfig
    from otshare.sharing import OTConfig

    rooms = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
    three = ("OTShare/EmptyRoom-TopLeft-v0", "OTShare/EmptyRoom-TopRight-v0",
             "OTShare/EmptyRoom-BottomRight-v0")
    sac = SACConfig(buffer_size=300, batch_size=16, learning_starts=40)
    base = TrainConfig(tasks=rooms, total_steps=320, eval_every=80, eval_episodes=2, sac=sac)
    return {
        "sac-none": dataclasses.replace(base, sharing="none"),
        "sac-full": dataclasses.replace(base, sharing="full"),
        "sac-ot": dataclasses.replace(base, sharing="ot"),
        "sac-ot-all-3tasks": dataclasses.replace(
            base, tasks=three, total_steps=300, eval_every=50, share_with="all",
            ot=OTConfig(max_weight=0.8)),
        "sac-cds-all-3tasks": dataclasses.replace(
            base, tasks=three, total_steps=300, eval_every=50, sharing="cds", share_with="all"),
        "sac-oracle": dataclasses.replace(base, tasks=three, total_steps=300, eval_every=50,
                                          sharing="oracle", groups=("0+1",)),
        "sac-full-nstep": dataclasses.replace(
            base, sharing="full", sac=dataclasses.replace(sac, n_step=3)),
        "sac-ot-relabel": dataclasses.replace(
            base, tasks=("OTShare/MultiColorRoom-v0:n_goals=2,target_color=red",
                         "OTShare/MultiColorRoom-v0:n_goals=2,target_color=green"),
            share_reward="relabel"),
        "ppo": TrainConfig(tasks=rooms, algo="ppo", sharing="none", total_steps=2 * 256,
                           eval_episodes=2, ppo=PPOConfig(num_steps=64, minibatch_size=32,
                                                          update_epochs=2)),
    }


def _read(path: Path) -> list[dict]:
    # run_dir's reader, not the read_rows fixture of tests/conftest.py: main() runs without pytest
    from otshare.train.run_dir import TIMING_COLUMNS, read_rows

    return [{RENAMED.get(k, k): v for k, v in r.items() if k not in TIMING_COLUMNS}
            for r in read_rows(path)]


def _versions() -> dict:
    import importlib.metadata as md

    return {p: md.version(p) for p in ("jax", "jaxlib", "flax", "optax", "numpy", "minigrid",
                                       "gymnasium")}


def _run(name: str, out: Path) -> dict:
    from otshare.train import train

    train(_cases()[name], out, progress=False)
    return {"metrics": _read(out / "metrics.csv"), "sharing": _read(out / "sharing.csv")}


CASES = ("sac-none", "sac-full", "sac-ot", "sac-ot-all-3tasks", "sac-cds-all-3tasks",
         "sac-oracle", "sac-full-nstep", "sac-ot-relabel", "ppo")


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_run_matches_its_golden_values(name, tmp_path):
    where = golden_dir()
    if where is None:
        pytest.skip(f"no golden values for this CPU ({cpu_name()}); see the module docstring")
    golden = json.loads((where / f"{name}.json").read_text())
    if golden["versions"]["jax"] != _versions()["jax"]:
        pytest.skip(f"golden values written with jax {golden['versions']['jax']}")
    got = _run(name, tmp_path / name)
    for table in ("metrics", "sharing"):
        want = golden[table]
        assert len(got[table]) == len(want), f"{table}.csv: {len(got[table])} rows, want {len(want)}"
        for k, (g, w) in enumerate(zip(got[table], want)):
            assert g == w, f"{table}.csv row {k} differs: {_diff(g, w)}"


def _diff(got: dict, want: dict) -> str:
    keys = sorted(set(got) | set(want))
    return "; ".join(f"{k}: {got.get(k)!r} (golden {want.get(k)!r})" for k in keys
                     if got.get(k) != want.get(k))


def test_golden_files_cover_every_case_and_hold_values():
    sets = [d for d in GOLDEN_ROOT.iterdir() if d.is_dir()]
    assert sets
    for name, where in ((n, d) for d in sets for n in CASES):
        data = json.loads((where / f"{name}.json").read_text())
        assert data["metrics"], (where.name, name)
        returns = [float(r["eval_return"]) for r in data["metrics"]]
        assert all(math.isfinite(r) for r in returns), name


def main() -> None:
    import tempfile

    where = GOLDEN_ROOT / cpu_name()  # this CPU's own set
    where.mkdir(parents=True, exist_ok=True)
    names = sys.argv[1:] or CASES
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            data = {"versions": _versions(), "cpu": cpu_name(), **_run(name, Path(tmp) / name)}
            (where / f"{name}.json").write_text(json.dumps(data, indent=1) + "\n")
            print(f"wrote {where / name}.json: {len(data['metrics'])} metrics rows, "
                  f"{len(data['sharing'])} sharing rows")


if __name__ == "__main__":
    main()
