"""The session's Docker images, a pytest plugin (``pytest_plugins = ["tests.docker_fixtures"]``).

See tests/docker_support.py.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator

import pytest

from tests.docker_support import (
    BUILD_ID,
    BUILD_TIMEOUT_S,
    Images,
    clean_env,
    remove_images,
    run,
    say,
)


@pytest.fixture(scope="session")
def docker_images(request: pytest.FixtureRequest) -> Iterator[Images]:
    # Developers iterating on a test: DUALGRASP_E2E_IMAGES=SERVICE,LB uses images built
    # before (scripts/docker-build.sh) and leaves them alone.
    given = os.environ.get("DUALGRASP_E2E_IMAGES", "")
    if given:
        service, lb = given.split(",")
        yield Images(service, lb, "")
        return
    images = Images(f"dualgrasp-e2e:{BUILD_ID}", f"dualgrasp-lb-e2e:{BUILD_ID}", "")
    try:
        base = run(["bash", "scripts/docker-base-image.sh"], env=clean_env(),
                   timeout=BUILD_TIMEOUT_S)  # fmt: skip
        base_tag = base.stdout.strip().splitlines()[-1]
        say(request.config, f"base image {base_tag} ({base.stderr.strip()!r})")
        built = run(
            ["bash", "scripts/docker-build.sh", "--base", base_tag, "-t", images.service,
             "--lb-tag", images.lb, "--", "--build-arg", f"BUILD_ID={BUILD_ID}"],
            env=clean_env(PYTHON=sys.executable),
            timeout=BUILD_TIMEOUT_S,
        )  # fmt: skip
        for line in built.stderr.strip().splitlines():
            if line.startswith("docker-build:"):
                say(request.config, line)
        yield Images(images.service, images.lb, base_tag)
    finally:
        remove_images(images)
