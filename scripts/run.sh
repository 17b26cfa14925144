#!/usr/bin/env bash
# The main job. Sets up .venv on first use, then compares the sharing rules none, full and ot on
# the built-in `rooms` suite (3 seeds, 1-3.5 minutes on 2 cores): a table of the rules with 95%
# CIs, the report and its figures under runs/compare-rooms/. Run again, it reuses finished runs.
# Extra arguments go to `otshare` instead, e.g. `bash scripts/run.sh toy` or `... --help`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/ensure_env.sh"
if [ "$#" -eq 0 ]; then
  set -- compare --suite rooms --rules none,full,ot --seeds 3 --out runs/compare-rooms
fi
exec "$root/.venv/bin/otshare" "$@"
