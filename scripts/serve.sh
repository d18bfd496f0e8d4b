#!/usr/bin/env bash
# Run the service on a fresh machine: a virtual environment with the pinned dependencies,
# then `python -m service` on ${DUALGRASP_HOST:-0.0.0.0}, port --port N, else
# ${DUALGRASP_PORT:-8000}. Settings: DUALGRASP_* (docs/api.md, "Settings").
# The install runs only when pyproject.toml or constraints.txt changed since the last one
# (their hash is stamped in the venv), so a restart starts at once.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() { echo "usage: scripts/serve.sh [--port N]   (or DUALGRASP_PORT=N; default 8000)"; }
while [ $# -gt 0 ]; do
  case "$1" in
    --port) [ $# -ge 2 ] || { usage >&2; exit 2; }; export DUALGRASP_PORT="$2"; shift 2 ;;
    --port=*) export DUALGRASP_PORT="${1#--port=}"; shift ;;
    -h|--help) usage; exit 0 ;;
    *) usage >&2; exit 2 ;;
  esac
done
port="${DUALGRASP_PORT:-8000}"
case "$port" in
  ''|*[!0-9]*) echo "serve.sh: the port must be a number, not '$port'" >&2; exit 2 ;;
esac

venv="${DUALGRASP_VENV:-.venv}"
python="${PYTHON:-python3}"
stamp="$venv/.dualgrasp-deps"
if [ ! -x "$venv/bin/python" ]; then
  why="first run, about a minute"
  "$python" -m venv "$venv"
elif [ -f "$stamp" ]; then
  why="the dependencies changed, about a minute"
else
  why="about a minute"
fi
want="$(cat pyproject.toml constraints.txt | sha256sum | cut -d ' ' -f 1)"
if [ "$(cat "$stamp" 2>/dev/null || true)" != "$want" ]; then
  echo "installing into $venv ($why)"
  # service: the app; client: httpx for dualgrasp.client and the docs' Python examples.
  "$venv/bin/python" -m pip install --quiet -c constraints.txt -e ".[service,client]"
  echo "$want" > "$stamp"
fi
host="${DUALGRASP_HOST:-0.0.0.0}"
case "$host" in
  0.0.0.0|::|'[::]') shown=127.0.0.1; where=" (listening on every interface)" ;;
  *:*) shown="[$host]"; where="" ;;
  *) shown="$host"; where="" ;;
esac
echo "serving on http://$shown:$port/$where: the operator page; the API at /docs. Ctrl-C stops."
exec "$venv/bin/python" -m service
