#!/usr/bin/env bash
# The whole test suite. Sets up .venv on first use. Extra arguments go to pytest.
# On a machine with two or more CPUs the suite runs on two worker processes (pytest-xdist, each
# test file on one worker so that its module-scoped fixtures are built once); docs/testing.md
# gives the suite's times on the 2-core machine. Give -n 0 (or any -n / -p no:xdist)
# to choose yourself, e.g. `bash scripts/test.sh -n 0` for one process.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/ensure_env.sh"
cd "$root"
workers=()
if ! printf '%s\n' "$@" | grep -qE '^(-n|--numprocesses|-pno:xdist|no:xdist)'; then
  if [ "$(nproc 2>/dev/null || echo 1)" -ge 2 ]; then
    workers=(-n 2 --dist loadfile)
  fi
fi
exec "$root/.venv/bin/python" -m pytest "${workers[@]}" "$@"
