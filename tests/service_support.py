"""Helpers of the service tests: generated images and boundaries, a live server handle.

Images are generated with OpenCV, so no binary files live in the repo.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent

#: Upper bound on any wait in these tests (s); every loop polls against a deadline.
WAIT_S = 30.0


# ---------------------------------------------------------------- images


def encode(image: np.ndarray, ext: str = ".png") -> bytes:
    ok, buf = cv2.imencode(ext, image)
    assert ok, ext
    return buf.tobytes()


def square_image() -> np.ndarray:
    """The paper's artificial 50 x 50 square (section 4), dark on a bright field."""
    img = np.full((80, 80), 255, np.uint8)
    img[15:65, 15:65] = 0
    return img


def part_image(size: int = 600) -> np.ndarray:
    """A machined-looking part: an asymmetric plate with a notch and a bore (grey, 8 bit)."""
    img = np.full((size, size), 30, np.uint8)
    s = size / 600
    poly = np.array(
        [[90, 120], [470, 80], [520, 300], [430, 330], [450, 500], [150, 520], [110, 330]],
        np.float64,
    )
    cv2.fillPoly(img, [np.round(poly * s).astype(np.int32)], 220)
    cv2.circle(img, (round(260 * s), round(260 * s)), round(55 * s), 30, -1)
    cv2.rectangle(img, (round(300 * s), round(60 * s)), (round(340 * s), round(130 * s)), 30, -1)
    return img


def uniform_image() -> np.ndarray:
    return np.full((40, 40), 128, np.uint8)


def png_declaring(width: int, height: int) -> bytes:
    """A ~1 KB PNG whose IHDR declares ``width x height`` (its data would not decode)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return len(data).to_bytes(4, "big") + kind + data + crc.to_bytes(4, "big")

    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big") + bytes([8, 0, 0, 0, 0])
    idat = zlib.compress(b"\x00" * 4096, 9)
    out = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat)
    out += chunk(b"tEXt", b"pad\x00" + b"x" * max(0, 1024 - len(out) - 24))
    return out + chunk(b"IEND", b"")


def square_boundary(side: int = 40) -> list[list[float]]:
    """The outline of an axis-aligned square, one point per pixel step, clockwise on screen."""
    pts: list[list[float]] = []
    for x in range(side):
        pts.append([float(x), 0.0])
    for y in range(side):
        pts.append([float(side), float(y)])
    for x in range(side, 0, -1):
        pts.append([float(x), float(side)])
    for y in range(side, 0, -1):
        pts.append([0.0, float(y)])
    return pts


def ellipse_boundary(n: int = 400, a: float = 120.0, b: float = 70.0) -> list[list[float]]:
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    pts: list[list[float]] = (
        np.column_stack([300 + a * np.cos(t), 200 + b * np.sin(t)]).round(3).tolist()
    )
    return pts


# ---------------------------------------------------------------- live server


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Hold:
    """A test-held job (``DUALGRASP_TEST_HOLD_DIR``, :mod:`service._testhold`): a request
    sent with :attr:`headers` keeps its worker until :meth:`release`."""

    directory: Path
    token: str

    @property
    def headers(self) -> dict[str, str]:
        return {"x-dualgrasp-test-hold": self.token}

    @property
    def path(self) -> str:
        return str(self.directory / self.token)

    def held(self) -> bool:
        """A worker has the job and is holding it."""
        return (self.directory / f"{self.token}.held").exists()

    def worker_pid(self) -> int:
        return int((self.directory / f"{self.token}.held").read_text())

    def release(self) -> None:
        (self.directory / f"{self.token}.release").touch()


@dataclass
class LiveServer:
    """A ``python -m service`` process bound to 127.0.0.1."""

    proc: subprocess.Popen[bytes]
    port: int
    log_path: Path
    env: dict[str, str] = field(default_factory=dict)
    hold_dir: Path | None = None
    _holds: int = 0

    def hold(self) -> Hold:
        """A new hold token for a request to this server."""
        assert self.hold_dir is not None, "started without DUALGRASP_TEST_HOLD_DIR"
        self._holds += 1
        return Hold(self.hold_dir, f"h{self._holds}")

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def client(self, **kw: Any) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=WAIT_S, **kw)

    def log_lines(self) -> list[dict[str, Any]]:
        out = []
        for line in self.log_path.read_text(errors="replace").splitlines():
            with contextlib.suppress(ValueError):
                out.append(json.loads(line))
        return out

    def worker_pids(self) -> list[int]:
        """Child processes of the server that are pool workers (``spawn`` children)."""
        pids = []
        for task in Path(f"/proc/{self.proc.pid}/task").iterdir():
            with contextlib.suppress(OSError):
                pids += [int(p) for p in (task / "children").read_text().split()]
        workers = []
        for pid in pids:
            with contextlib.suppress(OSError):
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
                if b"multiprocessing.spawn" in cmd and b"resource_tracker" not in cmd:
                    workers.append(pid)
        return sorted(workers)

    def metric(self, name: str) -> float:
        """The value of an unlabelled sample (or the sum over labels) in /metrics."""
        text = httpx.get(self.url + "/metrics", timeout=WAIT_S).text
        total, seen = 0.0, False
        for line in text.splitlines():
            if line.startswith("#"):
                continue
            key, _, value = line.rpartition(" ")
            if key == name or key.startswith(name + "{"):
                total += float(value)
                seen = True
        assert seen, f"{name} not in /metrics"
        return total

    def wait_until(self, predicate: Callable[[], bool], what: str, timeout: float = WAIT_S) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            assert self.proc.poll() is None, f"server exited while waiting for {what}"
            time.sleep(0.01)
        raise AssertionError(f"timed out waiting for {what}")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(WAIT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(WAIT_S)
        return self.proc.returncode


def start_server(env: dict[str, str], log_dir: Path) -> LiveServer:
    port = free_port()
    log_path = log_dir / f"server-{port}.log"
    hold_dir = log_dir / f"holds-{port}"
    hold_dir.mkdir()
    full_env = {
        **{k: v for k, v in os.environ.items() if not k.startswith("DUALGRASP_")},
        "DUALGRASP_HOST": "127.0.0.1",
        "DUALGRASP_PORT": str(port),
        "DUALGRASP_WORKERS": "1",
        "DUALGRASP_TEST_HOLD_DIR": str(hold_dir),
        **env,
    }
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service"],
            cwd=ROOT,
            env=full_env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    holds = hold_dir if full_env["DUALGRASP_TEST_HOLD_DIR"] else None
    server = LiveServer(proc, port, log_path, env, holds)

    def ready() -> bool:
        try:
            return httpx.get(server.url + "/readyz", timeout=1.0).status_code == 200
        except httpx.TransportError:
            return False

    try:
        server.wait_until(ready, "the server to become ready")
    except AssertionError:
        server.stop()
        raise AssertionError("server did not start:\n" + log_path.read_text()) from None
    return server


# ---------------------------------------------------------------- a slow, valid job


def ellipse_body(n: int) -> bytes:
    """A JSON boundary of ``n`` points on a large ellipse (~18 bytes per point)."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    pts = np.column_stack([5000 + 4000 * np.cos(t), 5000 + 2500 * np.sin(t)]).round(2)
    return json.dumps({"boundary": pts.tolist()}).encode()


_SLOW: dict[str, tuple[bytes, float]] = {}

#: Query of the slow job: the paper's pipeline, linear in the points at every stage.
SLOW_QUERY = {"profile": "paper"}


def slow_boundary(min_seconds: float = 0.6) -> tuple[bytes, float]:
    """A valid boundary that keeps a worker busy for ``min_seconds`` or more, and its time.

    Pathological only by size: parsing and validating the JSON is linear in the points
    (service code) and so is every stage of the paper's pipeline. The size is calibrated
    here by running the worker's own job function in this process, so the tests adapt to
    the machine and to the library's speed instead of assuming either.
    """
    from service.jobs import Job, run_job

    if "body" not in _SLOW:
        n = 25_000
        while True:
            body = ellipse_body(n)
            job = Job("boundary", body, dict(SLOW_QUERY), None, "json", False, 10**9, 10**8)
            start = time.perf_counter()
            reply = run_job(job)
            elapsed = time.perf_counter() - start
            assert reply.ok, reply
            if elapsed >= min_seconds or n >= 3_200_000:
                _SLOW["body"] = (body, elapsed)
                break
            n *= 2
    return _SLOW["body"]


#: Settings of a live server that accepts the slow boundary (and does not time it out).
SLOW_LIMITS = {
    "DUALGRASP_MAX_BOUNDARY_POINTS": "4000000",
    "DUALGRASP_MAX_BODY_BYTES": str(128 * 1024 * 1024),
    "DUALGRASP_TIMEOUT_S": "120",
}


def hold_job(hold: Hold) -> Any:
    """The pool-level job of a :class:`Hold` (for tests of the pool on its own)."""
    from service.jobs import Job

    return Job("hold", hold.path.encode(), {}, None, "json", False, 10**9, 10**8)


# ---------------------------------------------------------------- worker targets


def exiting_worker(conn: Any, env: dict[str, str]) -> None:
    """A worker that dies before it reports ready (a broken install, say)."""
    raise SystemExit(1)


def flaky_worker(conn: Any, env: dict[str, str]) -> None:
    """The real worker, until the marker file named in ``env`` exists; then it cannot start."""
    if os.path.exists(env["TEST_MARKER"]):
        raise SystemExit(1)
    from service._worker import worker_main

    worker_main(conn, env)
