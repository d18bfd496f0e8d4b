"""Property-based run of schemathesis against the schema the service serves (issue 11).

Every operation of ``/openapi.json`` on a real server, ``--checks all`` (server errors,
status codes, content types, response headers and schemas, positive and negative data,
unsupported methods, ignored auth...), at most 30 examples per operation and phase, a
fixed seed (tests/schemathesis.toml). The one allowance and the check that keeps it
narrow are in tests/schemathesis_hooks.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.service_support import ROOT, LiveServer, start_server


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    # Named calibrations to find (the generated names rarely are one: "0" and "a" are the
    # shortest the pattern allows), among them files that cannot be used.
    calibrations = Path(tmp_path_factory.mktemp("calibrations"))
    (calibrations / "0.json").write_text('{"mm_per_px": 0.1}')
    (calibrations / "a.json").write_text('{"homography": [1e103, 0, 0, 0, 1, 0, 0, 0, 1]}')
    (calibrations / "A.json").write_text("[" * 30_000 + "]" * 30_000)
    server = start_server(
        {
            "DUALGRASP_WORKERS": "1",
            "DUALGRASP_TEST_HOLD_DIR": "",
            "DUALGRASP_LOG_LEVEL": "warning",
            "DUALGRASP_CALIBRATION_DIR": str(calibrations),
        },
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
    # Every operation ran, /v1/calibrate and the calibration forms of /v1/grasp included.
    for operation in ("POST /v1/calibrate", "POST /v1/grasp", "POST /v1/grasp/overlay"):
        assert operation in out, out[-3000:]
    for line in log.splitlines():  # the log stayed JSON throughout (worker warnings too)
        json.loads(line)
