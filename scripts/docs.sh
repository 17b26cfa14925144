#!/usr/bin/env bash
# The documentation site (MkDocs + mkdocstrings, mkdocs.yml): the guides of docs/ and the API
# reference built from the docstrings. Sets up .venv on first use.
#   bash scripts/docs.sh          # build it, strictly, into site/ (open site/index.html)
#   bash scripts/docs.sh serve    # serve it at http://127.0.0.1:8000, rebuilt on every edit
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/ensure_env.sh"
cd "$root"
if [ "${1:-build}" = "serve" ]; then
  exec "$root/.venv/bin/mkdocs" serve --strict
fi
"$root/.venv/bin/mkdocs" build --strict
echo "built: $root/site/index.html"
