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
# -qq: errors only. At -q pip passes on setuptools' BuildBackendWarning about editable
# installs of a flat layout, a notice that is no fault, printed before the first test.
"$venv/bin/python" -m pip install -qq --upgrade pip
"$venv/bin/python" -m pip install -qq -c constraints.txt -e ".[service,client,test]"

# The browser tests (tests/test_ui_browser.py) drive Debian's Chromium through Playwright;
# nothing downloads a browser. As root it is installed when missing; otherwise they skip.
if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "== apt-get install chromium"
    # apt's own notices (debconf's "delaying package configuration") only on failure.
    if ! apt_log="$(apt-get update -qq 2>&1 &&
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium 2>&1)"; then
      echo "$apt_log" >&2
      exit 1
    fi
  else
    echo "!! chromium is not installed and this is not root: THE BROWSER TESTS WILL BE SKIPPED" >&2
    echo "!! (install Debian's chromium package to run them)" >&2
  fi
fi
if command -v chromium >/dev/null 2>&1; then
  export DUALGRASP_REQUIRE_BROWSER=1
fi

# openapi-python-client pins httpx below our pin: it gets a venv of its own
# (tests/test_generated_client.py runs it on openapi/openapi.json).
codegen="${venv}-codegen"
case "$codegen" in /*) ;; *) codegen="$PWD/$codegen" ;; esac
rm -rf "$codegen"
"$python" -m venv "$codegen"
"$codegen/bin/python" -m pip install -qq --upgrade pip
"$codegen/bin/python" -m pip install -qq -r constraints-codegen.txt
export DUALGRASP_CODEGEN="$codegen/bin/openapi-python-client" DUALGRASP_REQUIRE_CODEGEN=1

echo "== ruff"
"$venv/bin/ruff" check dualgrasp service tests bench scripts
"$venv/bin/ruff" format --check dualgrasp service tests bench scripts
echo "== mypy"
"$venv/bin/mypy"
echo "== pytest"
if [ "$#" -gt 0 ]; then
  # Arguments of your own (a file, -k, -x): one plain run of what they select.
  exec "$venv/bin/pytest" "$@"
fi
# Without arguments, the whole suite in two runs. The tests that need no Docker run on
# every core (pytest-xdist; DUALGRASP_TEST_JOBS=1 for one), a file at a time per worker,
# so a file's live-service fixtures start once. The Docker end-to-end tests then run
# alone: they build images and time containers, and two of them at once would share the
# engine.
"$venv/bin/pytest" -n "${DUALGRASP_TEST_JOBS:-auto}" --dist loadfile -m "not docker"
"$venv/bin/pytest" -m docker
