#!/usr/bin/env bash
# Run the service on a fresh machine: a virtual environment with the pinned dependencies,
# then uvicorn on 0.0.0.0:${DUALGRASP_PORT:-8000}. Settings: DUALGRASP_* (see README).
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${DUALGRASP_VENV:-.venv}"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet -c constraints.txt -e ".[service]"
exec "$venv/bin/python" -m service
