"""What the Docker end-to-end modules share; the fixture is in tests/docker_fixtures.py.

- :func:`docker_unavailable`: why the engine cannot be used (the modules then skip loudly);
- ``docker_images`` (tests/docker_fixtures.py): the service image and the stack's
  balancer image, built once per test session from this checkout by the CI path
  (``scripts/docker-build.sh``), under tags unique to the run, labelled
  ``dualgrasp.build-id=<token>`` together with the build stage the legacy builder leaves
  behind, so that the cleanup removes exactly what this run made on a shared engine and
  nothing of anybody else's.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: This test session's mark on everything it builds.
BUILD_ID = f"e2e-{uuid.uuid4().hex[:10]}"
BUILD_TIMEOUT_S = 15 * 60


def docker_unavailable() -> str | None:
    """Why the engine cannot be used here, or None when it can."""
    if shutil.which("docker") is None:
        return "no `docker` command on PATH"
    try:
        proc = subprocess.run(
            ["docker", "info", "--format", "{{.ServerVersion}}"],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except subprocess.TimeoutExpired:
        return "`docker info` did not answer within 30 s"
    if proc.returncode != 0:
        return "`docker info` failed: " + (proc.stderr.strip().splitlines() or ["?"])[-1].rstrip(
            "."
        )
    return None


def clean_env(**extra: str) -> dict[str, str]:
    """The environment without any DUALGRASP_ or COMPOSE_ setting of the caller's."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("DUALGRASP_", "COMPOSE_", "OPENCV_IO_"))
    }
    env.update(extra)
    return env


def run(
    cmd: Sequence[str],
    *,
    env: dict[str, str] | None = None,
    timeout: float = 120,
    check: bool = True,
) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        list(cmd), capture_output=True, text=True, env=env, timeout=timeout, cwd=REPO
    )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{' '.join(cmd)} exited {proc.returncode}\n"
            f"--- stdout\n{proc.stdout[-4000:]}\n--- stderr\n{proc.stderr[-4000:]}"
        )
    return proc


def say(config: pytest.Config, message: str) -> None:
    """A line in the test log as it happens (timings, sizes): not captured by pytest."""
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    capture = config.pluginmanager.get_plugin("capturemanager")
    line = f"[docker e2e] {message}"
    if reporter is None or capture is None:  # pragma: no cover - -p no:terminal
        print(line, file=sys.stderr)
        return
    with capture.global_and_fixture_disabled():
        reporter.write_line(line)


@dataclass(frozen=True)
class Images:
    service: str
    lb: str
    base: str


def remove_images(images: Images) -> None:
    """Our two tags, then every image labelled with this session's build id (the stages)."""
    run(["docker", "image", "rm", "--force", images.service, images.lb], check=False)
    label = f"label=dualgrasp.build-id={BUILD_ID}"
    ours = run(["docker", "images", "-q", "--filter", label], check=False).stdout.split()
    if ours:
        run(["docker", "image", "rm", "--force", *sorted(set(ours))], check=False)
