#!/usr/bin/env bash
# The main job. Sets up .venv on first use, then runs `otshare toy` (thesis Table 4.1).
# Extra arguments go to `otshare`, e.g. `bash scripts/run.sh toy --json`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/ensure_env.sh"
if [ "$#" -eq 0 ]; then set -- toy; fi
exec "$root/.venv/bin/otshare" "$@"
