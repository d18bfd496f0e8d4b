#!/usr/bin/env bash
# Run the service on a fresh machine: a virtual environment with the pinned dependencies,
# then uvicorn on 0.0.0.0:${DUALGRASP_PORT:-8000}. Settings: DUALGRASP_* (see README).
# The install runs only when pyproject.toml or constraints.txt changed since the last one
# (their hash is stamped in the venv), so a restart starts at once.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${DUALGRASP_VENV:-.venv}"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
stamp="$venv/.dualgrasp-deps"
want="$(cat pyproject.toml constraints.txt | sha256sum | cut -d ' ' -f 1)"
if [ "$(cat "$stamp" 2>/dev/null || true)" != "$want" ]; then
  # service: the app; client: httpx for dualgrasp.client and the README's Python examples.
  "$venv/bin/python" -m pip install --quiet -c constraints.txt -e ".[service,client]"
  echo "$want" > "$stamp"
fi
exec "$venv/bin/python" -m service
