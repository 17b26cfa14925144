#!/usr/bin/env bash
# Create (once) and refresh (when pyproject.toml or constraints.txt change) the project-local
# virtual environment in .venv. Idempotent: a second call with nothing changed returns at once.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamp="$venv/.otshare-install-stamp"
want="$(cat "$root/pyproject.toml" "$root/constraints.txt" | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/otshare" ]; then
  exit 0
fi
python_bin="${PYTHON:-python3.11}"
command -v "$python_bin" >/dev/null 2>&1 || python_bin=python3
echo "otshare: setting up $venv (first use or changed dependencies) ..." >&2
[ -x "$venv/bin/python" ] || "$python_bin" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip >&2
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
  -c "$root/constraints.txt" -e "$root[dev]" >&2
echo "$want" > "$stamp"
