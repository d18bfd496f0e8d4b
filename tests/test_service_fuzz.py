"""Property-based run of schemathesis against the schema the service serves (issue 11).

Every operation of ``/openapi.json`` on a real server, ``--checks all`` (server errors,
status codes, content types, response headers and schemas, positive and negative data,
unsupported methods, ignored auth...), at most 30 examples per operation and phase, a
fixed seed (tests/schemathesis.toml). The one allowance and the check that keeps it
narrow are in tests/schemathesis_hooks.py.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.service_support import ROOT, LiveServer, start_server


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    server = start_server(
        {"DUALGRASP_WORKERS": "1", "DUALGRASP_TEST_HOLD_DIR": "", "DUALGRASP_LOG_LEVEL": "warning"},
        Path(tmp_path_factory.mktemp("fuzz")),
    )
    try:
        yield server
    finally:
        server.stop()


def test_served_schema_holds_for_generated_requests(fuzz_server: LiveServer) -> None:
    cli = Path(sys.executable).parent / "schemathesis"
    env = {**os.environ, "SCHEMATHESIS_HOOKS": "tests.schemathesis_hooks", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [str(cli), "--no-color", "--config-file", str(ROOT / "tests" / "schemathesis.toml"),
         "run", fuzz_server.url + "/openapi.json", "--checks", "all", "--workers", "1"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-8000:]
    assert "refused_only_for_content" in out or "passed" in out
    log = fuzz_server.log_path.read_text()
    assert "Traceback" not in log, log[-4000:]
