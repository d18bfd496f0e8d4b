#!/usr/bin/env bash
# The whole test suite from scratch: a fresh virtual environment, pinned dependencies,
# lint, types, then every test (the Docker end-to-end modules, compose and Swarm, run when
# `docker info` works).
set -euo pipefail
cd "$(dirname "$0")/.."

venv="${DUALGRASP_TEST_VENV:-.venv-test}"
python="${PYTHON:-python3}"
rm -rf "$venv"
"$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet -c constraints.txt -e ".[service,test]"

echo "== ruff"
"$venv/bin/ruff" check dualgrasp service tests bench
echo "== mypy"
"$venv/bin/mypy"
echo "== pytest"
"$venv/bin/pytest" "$@"
