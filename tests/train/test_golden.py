"""Golden runs: the values a tiny run of every rule and learner writes, committed, compared bit
for bit.

A refactor of the trainer must not change what a run computes. Each case below trains a tiny
config and compares every value of its ``metrics.csv`` and ``sharing.csv`` (timings excepted)
with committed values. A difference in any digit fails. When a change is *meant* to change a
run's numbers, regenerate and say in the commit which rows changed and why. Write a set from a
commit whose numbers are trusted (``git stash`` the change first), never from the change under
test.

Two kinds of set (docs/testing.md, "Golden runs"):

* ``golden/portable/``, checked on **every x86-64 CPU with AVX**: the cases run in a child
  process whose environment (:data:`PORTABLE_ENV`) pins every CPU-dependent kernel to one
  instruction set: XLA's code generation to AVX without its YNNPACK, XNNPACK and oneDNN
  kernels and on one thread, oneDNN to AVX, OpenBLAS's kernels (NumPy's matrix products, the
  LAPACK QR of the orthogonal initialisation) to Sandy Bridge's, NumPy's own dispatch to
  baseline SSE/AVX. The same values came out natively on an AVX-512 AMD EPYC and under
  ``qemu-x86_64 -cpu EPYC-Rome`` (AVX2) and ``-cpu SandyBridge`` (AVX only)::

      .venv/bin/python tests/train/test_golden.py --portable       # rewrites golden/portable/

* ``golden/<cpu>/``, the runs as users run them (native kernels), checked on the CPU that wrote
  them: XLA compiles for the host, so the same run on an AVX-512 Intel Xeon and on an AVX2 AMD
  EPYC differs from the 6th digit of the first losses on. ``<cpu>`` is the vendor and SIMD
  flags (:func:`cpu_name`); ``golden/GenuineIntel/`` (flags not recorded) serves any Intel CPU
  without a set of its own. On another CPU these are skipped, and so is a case a set lacks::

      .venv/bin/python tests/train/test_golden.py                  # rewrites golden/<this cpu>/

Either kind is skipped under another JAX version than the one that wrote it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

GOLDEN_ROOT = Path(__file__).parent / "golden"
PORTABLE = GOLDEN_ROOT / "portable"
PORTABLE_ENV: dict[str, str] = {
    "XLA_FLAGS": "--xla_cpu_max_isa=AVX --xla_cpu_experimental_ynn_fusion_type= "
                 "--xla_cpu_use_xnnpack=false --xla_cpu_use_onednn=false "
                 "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "ONEDNN_MAX_CPU_ISA": "AVX",
    "OPENBLAS_CORETYPE": "Sandybridge",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
    "JAX_PLATFORMS": "cpu",
}
"""The environment of the portable set's runs (module docstring). NumPy and OpenBLAS read it
when they are imported, XLA when its backend starts: hence a child process."""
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
    from otshare.agents.config import DQNConfig, PPOConfig, SACConfig
    from otshare.config import TrainConfig
    from otshare.sharing import AlignConfig, OTConfig

    rooms = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
    three = ("OTShare/EmptyRoom-TopLeft-v0", "OTShare/EmptyRoom-TopRight-v0",
             "OTShare/EmptyRoom-BottomRight-v0")
    sac = SACConfig(buffer_size=300, batch_size=16, learning_starts=40)
    base = TrainConfig(tasks=rooms, total_steps=320, eval_every=80, eval_episodes=2, sac=sac,
                       engine="python")  # the host path is what these values guard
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
        "sac-align-every2": dataclasses.replace(base, sharing="align",
                                                align=AlignConfig(every=2)),
        "sac-ot-partners-3tasks": dataclasses.replace(
            base, tasks=three, total_steps=300, eval_every=50, sharing="ot",
            ot=OTConfig(normalise="partners")),
        "sac-full-mixed": dataclasses.replace(base, sharing="full", share_update="mixed"),
        "dqn-ot": dataclasses.replace(base, algo="dqn", sharing="ot", dqn=DQNConfig(
            buffer_size=300, batch_size=16, learning_starts=40, exploration_updates=100)),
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
         "sac-oracle", "sac-full-nstep", "sac-ot-relabel", "sac-align-every2",
         "sac-ot-partners-3tasks", "sac-full-mixed", "dqn-ot", "ppo")


def _compare(got: dict, golden: dict) -> None:
    for table in ("metrics", "sharing"):
        want = golden[table]
        assert len(got[table]) == len(want), f"{table}.csv: {len(got[table])} rows, want {len(want)}"
        for k, (g, w) in enumerate(zip(got[table], want)):
            assert g == w, f"{table}.csv row {k} differs: {_diff(g, w)}"


def _golden(where: Path, name: str) -> dict:
    """The case's committed values; skipped where the set lacks it or another JAX wrote it."""
    path = where / f"{name}.json"
    if not path.is_file():
        pytest.skip(f"golden/{where.name} has no values for {name}")
    golden = json.loads(path.read_text())
    if golden["versions"]["jax"] != _versions()["jax"]:
        pytest.skip(f"golden/{where.name} was written with jax {golden['versions']['jax']}")
    return golden


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_run_matches_its_golden_values(name, tmp_path):
    where = golden_dir()
    if where is None:
        pytest.skip(f"no golden values for this CPU ({cpu_name()}); see the module docstring")
    golden = _golden(where, name)
    _compare(_run(name, tmp_path / name), golden)


def has_avx() -> bool:
    """An x86-64 CPU with AVX: what the portable set's pinned kernels need."""
    return "-avx" in cpu_name() and cpu_name().split("-")[0] in ("AuthenticAMD", "GenuineIntel")


def run_portable(names, out: Path) -> None:
    """Run the cases ``names`` in a child process with :data:`PORTABLE_ENV`, writing
    ``out/<name>.json``."""
    env = {**os.environ, **PORTABLE_ENV}
    subprocess.run([sys.executable, __file__, "--emit", str(out), *names], env=env, check=True)


@pytest.fixture(scope="module")
def portable_runs(tmp_path_factory) -> Path:
    """Every case run once, with the portable environment, in one child process."""
    if not has_avx():
        pytest.skip(f"the portable set needs an x86-64 CPU with AVX; this is {cpu_name()}")
    out = tmp_path_factory.mktemp("portable")
    run_portable(CASES, out)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_run_matches_the_portable_golden_values(name, portable_runs):
    golden = _golden(PORTABLE, name)
    got = json.loads((portable_runs / f"{name}.json").read_text())
    _compare(got, golden)


def _diff(got: dict, want: dict) -> str:
    keys = sorted(set(got) | set(want))
    return "; ".join(f"{k}: {got.get(k)!r} (golden {want.get(k)!r})" for k in keys
                     if got.get(k) != want.get(k))


def test_golden_files_hold_values_and_the_portable_set_covers_every_case():
    assert sorted(p.stem for p in PORTABLE.glob("*.json")) == sorted(CASES)
    sets = [d for d in GOLDEN_ROOT.iterdir() if d.is_dir()]
    for where, path in ((d, p) for d in sets for p in d.glob("*.json")):
        name = path.stem
        assert name in CASES, (where.name, name)
        data = json.loads(path.read_text())
        assert data["metrics"], (where.name, name)
        returns = [float(r["eval_return"]) for r in data["metrics"]]
        assert all(math.isfinite(r) for r in returns), name


def emit(out: Path, names) -> None:
    """Run the cases ``names`` in this process and write ``out/<name>.json``."""
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            data = {"versions": _versions(), "cpu": cpu_name(), **_run(name, Path(tmp) / name)}
            (out / f"{name}.json").write_text(json.dumps(data, indent=1) + "\n")
            print(f"wrote {out / name}.json: {len(data['metrics'])} metrics rows, "
                  f"{len(data['sharing'])} sharing rows", flush=True)


def main(argv: list[str]) -> None:
    """``--emit DIR [CASE ...]``: run here, write DIR; ``--portable [CASE ...]``: rewrite
    golden/portable/ (in a child with :data:`PORTABLE_ENV`); ``[CASE ...]``: rewrite this
    CPU's own set."""
    if argv[:1] == ["--emit"]:
        emit(Path(argv[1]), argv[2:] or CASES)
    elif argv[:1] == ["--portable"]:
        run_portable(argv[1:] or CASES, PORTABLE)
    else:
        emit(GOLDEN_ROOT / cpu_name(), argv or CASES)


if __name__ == "__main__":
    main(sys.argv[1:])
