"""Fixtures of the service tests (a pytest plugin: ``pytest_plugins = [...]``).

- ``service_app``: the real app (real library, real worker pool) with its lifespan
  running, driven in-process by an httpx ``ASGITransport``;
- ``live_server``: a factory of real ``python -m service`` processes on 127.0.0.1 and a
  free port, for what needs real sockets, signals and processes.
"""

from __future__ import annotations

import tempfile
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.app import create_app
from service.settings import Settings
from tests.service_support import LiveServer, start_server

# ---------------------------------------------------------------- in-process app


@pytest.fixture(scope="module")
def anyio_backend() -> str:
    return "asyncio"


@pytest.fixture(scope="module")
async def service_app(anyio_backend: str) -> AsyncIterator[Any]:
    """The app with two workers and small limits, lifespan running for the whole module."""
    app = create_app(
        Settings(
            workers=2,
            max_body_bytes=2_000_000,
            max_pixels=4_000_000,
            max_boundary_points=5_000,
            timeout_s=20.0,
        )
    )
    async with app.router.lifespan_context(app):
        yield app


@pytest.fixture
async def service_client(service_app: Any) -> AsyncIterator[httpx.AsyncClient]:
    transport = httpx.ASGITransport(app=service_app)
    async with httpx.AsyncClient(transport=transport, base_url="http://dualgrasp.test") as c:
        yield c


@pytest.fixture(scope="module")
def shared_live_server() -> Iterator[LiveServer]:
    """One server for a module's tests that neither kill workers nor need other settings:
    two workers, a 100 kB body limit, no test-held jobs."""
    with tempfile.TemporaryDirectory(prefix="dualgrasp-service-") as tmp:
        server = start_server(
            # No test-held jobs here: the hold header must be an ordinary request.
            {
                "DUALGRASP_WORKERS": "2",
                "DUALGRASP_MAX_BODY_BYTES": "100000",
                "DUALGRASP_TEST_HOLD_DIR": "",
            },
            Path(tmp),
        )
        try:
            yield server
        finally:
            server.stop()


@pytest.fixture
def live_server() -> Iterator[Callable[..., LiveServer]]:
    """Factory: ``live_server(DUALGRASP_TIMEOUT_S="1")`` -> a started server, stopped after."""
    servers: list[LiveServer] = []
    with tempfile.TemporaryDirectory(prefix="dualgrasp-service-") as tmp:

        def start(**env: str) -> LiveServer:
            server = start_server(env, Path(tmp))
            servers.append(server)
            return server

        yield start
        for server in servers:
            server.stop()
