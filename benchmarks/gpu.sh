#!/usr/bin/env bash
# The GPU figures of the benchmarks on a GPU machine, in one go, with the card recorded.
#
#   bash benchmarks/gpu.sh [OUT_DIR]        # default: benchmarks/results/gpu
#
# Needs a CUDA build of JAX in .venv, at the version constraints.txt pins for jax, e.g.
#   .venv/bin/pip install -c constraints.txt "jax[cuda12]"
# (the device machines reach no package index: install into .venv beforehand, or use a machine
# image that has it). Each benchmark writes its JSON under OUT_DIR, never over the CPU figures in
# benchmarks/results/. Quick mode keeps the whole script to a few minutes; drop QUICK=--quick
# for the full tables. The trainer's sharing rule runs on host NumPy on every device, so
# sharing_overhead and train_throughput measure the GPU update with the host rule.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${1:-benchmarks/results/gpu}"
quick="${QUICK---quick}"
py=.venv/bin/python
mkdir -p "$out"
if ! command -v nvidia-smi >/dev/null; then
  echo "no GPU here (no nvidia-smi): these figures need a machine with a GPU; nothing was run" >&2
  exit 1
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/card.csv"
"$py" - <<'EOF' | tee "$out/devices.txt"
import jax
devices = jax.devices()
print(jax.__version__, devices)
if devices[0].platform != "gpu":
    raise SystemExit("JAX sees no GPU: install a CUDA build of jax into .venv (see this script)")
EOF
# The benchmarks set XLA_FLAGS for one CPU thread unless it is set; on a GPU keep XLA's defaults.
export XLA_FLAGS="${XLA_FLAGS:-}"
run() { echo "== $*"; /usr/bin/time -f "%e s" "$py" "$@"; }
run benchmarks/ot_kernels.py $quick --out "$out/ot_kernels.json"
run benchmarks/sac_update.py $quick --out "$out/sac_update.json"
run benchmarks/sharing_overhead.py $quick --out "$out/sharing_overhead.json"
run benchmarks/train_throughput.py $quick --out "$out/train_throughput.json"
# the same traps comparison on the host path and fused (one compiled program per rule's seeds)
run benchmarks/fused_compare.py speed $quick --out runs/bench-fused-gpu --json "$out/fused_speed.json"
echo "figures in $out; record the card and the tables in benchmarks/NOTES.md"
