#!/usr/bin/env bash
# The main job. Sets up .venv on first use, then compares the sharing rules none, full and ot
# (and the matched baseline none-2x) on the built-in `rooms` suite, 3 seeds: a table of the rules
# with 95% CIs, the report and its figures in runs/compare-rooms/ of this checkout, whatever the
# current folder (OTSHARE_MAIN_OUT=DIR writes to DIR instead, relative to the checkout unless
# absolute). Run again, it reuses finished runs.
# Extra arguments go to `otshare` instead, e.g. `bash scripts/run.sh toy` or `... --help`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/ensure_env.sh"
if [ "$#" -eq 0 ]; then
  cd "$root"  # the record then names the folder as the README does: runs/compare-rooms
  set -- compare --suite rooms --rules none,full,ot --seeds 3 \
    --out "${OTSHARE_MAIN_OUT:-runs/compare-rooms}"
fi
exec "$root/.venv/bin/otshare" "$@"
