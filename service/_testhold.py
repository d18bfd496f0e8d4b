"""A test-only job that holds its worker until the test lets it go (``DUALGRASP_TEST_HOLD_DIR``).

Fault tests (a worker killed mid-job, a stop with requests queued, a full queue, a time
limit) need a job that is *certainly* still running when they act. A calibrated slow
computation only usually is: on a loaded machine it can finish before the kill arrives.
This job runs until the file ``<token>.release`` appears, and announces itself with
``<token>.held`` as soon as a worker has it, so a test waits for facts, not for time.

Only :mod:`service.app` creates such jobs, only when the setting is on, which
:class:`service.settings.Settings` refuses unless the server listens on loopback.
"""

from __future__ import annotations

import json
import os
import re
import time

__all__ = ["HOLD_HEADER", "hold", "hold_path"]

#: Request header naming the hold token (not in the OpenAPI: no deployment has it).
HOLD_HEADER = "x-dualgrasp-test-hold"
_TOKEN = re.compile(r"[A-Za-z0-9_-]{1,64}")
#: A job that is never released still ends (the test has failed by then).
_MAX_HOLD_S = 300.0


def hold_path(directory: str, token: str) -> str | None:
    """``<directory>/<token>`` for a sane token, else None."""
    if not _TOKEN.fullmatch(token):
        return None
    return os.path.join(directory, token)


def hold(path: str) -> bytes:
    """Create ``path.held``, wait for ``path.release``, return a small JSON body."""
    with open(path + ".held", "w") as f:
        f.write(str(os.getpid()))
    deadline = time.monotonic() + _MAX_HOLD_S
    while not os.path.exists(path + ".release") and time.monotonic() < deadline:
        time.sleep(0.005)
    return json.dumps({"held": os.path.basename(path), "pid": os.getpid()}).encode()
