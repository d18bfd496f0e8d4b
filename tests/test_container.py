"""End to end on a real Docker engine: the repository's image and compose.yaml (issue 4).

Runs whenever ``docker info`` answers; skipped, loudly, elsewhere. The module builds all it
needs from the checkout: the Debian base image (``scripts/docker-base-image.sh``, kept
between runs under its tag ``dualgrasp-base:<codename>``), the service image
(``scripts/docker-build.sh``, a tag unique to this run) and a compose project of its own
on a free loopback port. Every container, network and image tag it makes is removed at the
end, also when a step fails.

The steps run in file order against one stack; the last one stops it.
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import time
import uuid
import warnings
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest

from tests.docker_support import docker_unavailable

# Builds an image and starts compose stacks: minutes, not the default per-test limit.
pytestmark = [pytest.mark.docker, pytest.mark.timeout(1800)]
pytest_plugins = ["tests.docker_fixtures"]

REPO = Path(__file__).resolve().parents[1]
TOKEN = uuid.uuid4().hex[:10]
PROJECT = f"dualgrasp-e2e-{TOKEN}"
HEALTHY_WITHIN_S = 30.0
#: The image's fixed non-root uid (Dockerfile, ARG UID).
UID = 10001


def _compose_command() -> list[str] | None:
    """``docker compose`` (v2 plugin) or ``docker-compose`` (v1, Debian's package)."""
    for cmd in (["docker", "compose"], ["docker-compose"]):
        if shutil.which(cmd[0]) is None:
            continue
        try:
            ok = subprocess.run([*cmd, "version"], capture_output=True, timeout=30)
        except subprocess.TimeoutExpired:
            continue
        if ok.returncode == 0:
            return cmd
    return None


_reason = docker_unavailable()
_compose = None if _reason else _compose_command()
if _reason is None and _compose is None:
    _reason = "no compose tool (`docker compose` or `docker-compose`)"
if _reason is not None:
    _banner = (
        "DOCKER END-TO-END TESTS NOT RUN (tests/test_container.py): "
        f"{_reason}. The image, compose.yaml and the container's behaviour are UNTESTED."
    )
    warnings.warn(_banner, stacklevel=1)
    pytest.skip(_banner, allow_module_level=True)

import cv2  # noqa: E402  (after the skip: only needed when the engine is there)
import httpx  # noqa: E402
import numpy as np  # noqa: E402

import dualgrasp  # noqa: E402
from tests.docker_support import Images  # noqa: E402
from tests.docker_support import clean_env as _env  # noqa: E402
from tests.docker_support import run as _run  # noqa: E402
from tests.docker_support import say as _say  # noqa: E402

COMPOSE: list[str] = _compose or []


# ----------------------------------------------------------------------------- helpers


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _png_chunk(kind: bytes, payload: bytes) -> bytes:
    return (
        struct.pack(">I", len(payload))
        + kind
        + payload
        + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF)
    )


def _png_declaring(width: int, height: int) -> bytes:
    """A valid PNG signature and header for width x height, with one tiny data chunk: a
    small body that declares a huge image."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 64)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", idat)
        + _png_chunk(b"IEND", b"")
    )


def _part_image(width: int, height: int) -> bytes:
    """A dark, asymmetric planar part with a hole on a light background, as PNG."""
    img = np.full((height, width), 230, np.uint8)
    outline = np.array(
        [[0.15, 0.2], [0.7, 0.12], [0.85, 0.45], [0.6, 0.5], [0.65, 0.85], [0.2, 0.8]]
    ) * [width, height]
    cv2.fillPoly(img, [np.round(outline).astype(np.int32)], 40)
    cv2.circle(img, (int(0.4 * width), int(0.4 * height)), int(0.06 * min(width, height)), 230, -1)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bytes(buf.tobytes())


def _gear_image(width: int, height: int, teeth: int) -> bytes:
    """A gear with many square teeth, as PNG: a long boundary in a small file."""
    img = np.full((height, width), 230, np.uint8)
    t = np.linspace(0.0, 2.0 * np.pi, 40 * teeth, endpoint=False)
    r = 0.4 * min(width, height) * (1 + 0.08 * np.sign(np.sin(teeth * t)) + 0.01 * np.sin(7 * t))
    outline = np.stack([width / 2 + r * np.cos(t), height / 2 + 0.9 * r * np.sin(t)], axis=1)
    cv2.fillPoly(img, [np.round(outline).astype(np.int32)], 40)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bytes(buf.tobytes())


def _part_boundary(n: int) -> list[list[float]]:
    """An ordered closed boundary: a lobed curve (non-convex, no symmetry), n points (px)."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    r = 150.0 + 30.0 * np.sin(3.0 * t) + 12.0 * np.cos(5.0 * t + 0.4)
    pts = np.stack([300.0 + r * np.cos(t), 260.0 + 0.8 * r * np.sin(t)], axis=1)
    return [[float(x), float(y)] for x, y in pts]


def _contacts(result: Any) -> list[dict[str, Any]]:
    """The library's contacts in the shape of the service's JSON."""
    return [
        {
            "index": int(c.index),
            "point": [float(c.point[0]), float(c.point[1])],
            "normal": [float(c.normal[0]), float(c.normal[1])],
            "dual": [float(c.dual[0]), float(c.dual[1])],
            "sign": int(c.sign),
        }
        for c in result.contacts
    ]


def _assert_same_grasp(doc: dict[str, Any], result: Any) -> None:
    """The service's document against the in-process result for the same input.

    Indices, signs and the condition must be identical. Coordinates are compared to 1e-9
    relative: the host process and the container may run different BLAS kernels (the host
    can set OPENBLAS_CORETYPE), which may move the last bits of a tangent fit.
    """
    assert doc["found"] is result.found
    assert doc["condition"] == result.condition
    expected = _contacts(result)
    got = doc["contacts"]
    assert [c["index"] for c in got] == [c["index"] for c in expected]
    assert [c["sign"] for c in got] == [c["sign"] for c in expected]
    for g, e in zip(got, expected, strict=True):
        for key in ("point", "normal", "dual"):
            assert g[key] == pytest.approx(e[key], rel=1e-9, abs=1e-12), key
    assert doc["center_of_mass"] == pytest.approx(list(result.center_of_mass), rel=1e-9)


# ---------------------------------------------------------------------------- fixtures


@dataclass
class Stack:
    """The running compose project."""

    env: dict[str, str]
    url: str
    container: str
    up_to_healthy_s: float
    notes: list[str] = field(default_factory=list)

    def compose(self, *args: str, timeout: float = 120, check: bool = True) -> Any:
        return _run(
            [*COMPOSE, "-p", PROJECT, "-f", str(REPO / "compose.yaml"), *args],
            env=self.env,
            timeout=timeout,
            check=check,
        )

    def inspect(self, template: str) -> str:
        return _run(["docker", "inspect", "--format", template, self.container]).stdout.strip()

    def exec(self, *cmd: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        return _run(["docker", "exec", self.container, *cmd], check=check, timeout=60)

    def health_log(self) -> list[dict[str, Any]]:
        log: list[dict[str, Any]] = json.loads(self.inspect("{{json .State.Health.Log}}"))
        return log


@pytest.fixture(scope="module")
def image(docker_images: Images, request: pytest.FixtureRequest) -> str:
    """The service image, built from this checkout by the CI path (scripts/), once per
    session (tests/docker_support.py), removed with its own build stage only."""
    size = int(
        _run(
            ["docker", "image", "inspect", "--format", "{{.Size}}", docker_images.service]
        ).stdout.strip()
    )
    _say(request.config, f"image {docker_images.service}: {size / 1e6:.0f} MB")
    return docker_images.service


@pytest.fixture(scope="module")
def stack(image: str, request: pytest.FixtureRequest) -> Iterator[Stack]:
    """``compose up`` of the repository's compose.yaml with the built image."""
    port = _free_port()
    env = _env(
        DUALGRASP_IMAGE=image,
        DUALGRASP_PUBLISH=f"127.0.0.1:{port}",
        # Room for step 6's slow request (its time and its long boundary); every other
        # setting is compose.yaml's default.
        DUALGRASP_TIMEOUT_S="30",
        DUALGRASP_MAX_BOUNDARY_POINTS="1000000",
    )
    failed_before = request.session.testsfailed
    st = Stack(env=env, url=f"http://127.0.0.1:{port}", container="", up_to_healthy_s=-1.0)
    try:
        t0 = time.monotonic()
        st.compose("up", "--detach", "--no-build")
        st.container = st.compose("ps", "-q", "dualgrasp").stdout.strip()
        assert st.container, "compose up started no container"
        status = ""
        while time.monotonic() - t0 < 2 * HEALTHY_WITHIN_S:
            status = st.inspect("{{.State.Status}} {{.State.Health.Status}}")
            if status == "running healthy" or not status.startswith("running"):
                break
            time.sleep(0.2)
        st.up_to_healthy_s = time.monotonic() - t0
        _say(request.config, f"compose up -> healthy: {st.up_to_healthy_s:.1f} s ({status})")
        yield st
    finally:
        if request.session.testsfailed > failed_before and st.container:
            logs = _run(["docker", "logs", "--tail", "60", st.container], check=False)
            _say(request.config, "container log (tail):\n" + logs.stdout + logs.stderr)
        st.compose("down", "--volumes", "--remove-orphans", "--timeout", "5", check=False)
        # Whatever down missed (a failed up, a renamed container): by the project label.
        label = f"label=com.docker.compose.project={PROJECT}"
        left = _run(["docker", "ps", "-aq", "--filter", label], check=False).stdout.split()
        if left:
            _run(["docker", "rm", "--force", "--volumes", *left], check=False)
        nets = _run(["docker", "network", "ls", "-q", "--filter", label], check=False)
        if nets.stdout.split():
            _run(["docker", "network", "rm", *nets.stdout.split()], check=False)
        assert not _run(["docker", "ps", "-aq", "--filter", label]).stdout.split()
        assert not _run(["docker", "network", "ls", "-q", "--filter", label]).stdout.split()


@pytest.fixture(scope="module")
def client(stack: Stack) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=stack.url, timeout=60.0) as c:
        yield c


@pytest.fixture(scope="module")
def sample_png() -> bytes:
    return _part_image(600, 400)


def _worker_pids(stack: Stack) -> list[int]:
    """Worker processes of the pool, read from /proc inside the container: children of the
    server (PID 1) started by multiprocessing (``--multiprocessing-fork``)."""
    probe = (
        "import os\n"
        "for p in filter(str.isdigit, os.listdir('/proc')):\n"
        "    try:\n"
        "        argv = open('/proc/%s/cmdline' % p, 'rb').read().split(b'\\0')\n"
        "        ppid = open('/proc/%s/stat' % p).read().rsplit(')', 1)[1].split()[1]\n"
        "    except OSError:\n"
        "        continue\n"
        "    if ppid == '1' and b'--multiprocessing-fork' in argv:\n"
        "        print(p)\n"
    )
    out = stack.exec("/opt/venv/bin/python", "-c", probe).stdout
    return sorted(int(p) for p in out.split())


# ------------------------------------------------------------------------------- steps


def test_image_holds_only_what_it_runs(image: str) -> None:
    """Multi-stage result: non-root fixed uid, exec-form CMD, curl-less healthcheck, the two
    pixel limits equal, and no compilers, pip, caches or tests inside."""
    cfg = json.loads(
        _run(["docker", "image", "inspect", "--format", "{{json .Config}}", image]).stdout
    )
    assert cfg["User"] == f"{UID}:{UID}"
    assert cfg["Cmd"][0].endswith("python") and cfg["Cmd"][1:] == ["-m", "service"]
    assert not cfg.get("Entrypoint")
    assert cfg["Healthcheck"]["Test"][0] == "CMD"
    assert "/healthz" in " ".join(cfg["Healthcheck"]["Test"])  # liveness, not readiness
    env = dict(item.split("=", 1) for item in cfg["Env"])
    assert env["OPENCV_IO_MAX_IMAGE_PIXELS"] == env["DUALGRASP_MAX_PIXELS"] == "40000000"

    probe = (
        "import importlib.util, os, shutil, sys\n"
        "bad = [c for c in ('gcc', 'cc', 'g++', 'clang', 'make', 'curl', 'pip', 'pip3')"
        " if shutil.which(c)]\n"
        "bad += [m for m in ('pip', 'setuptools') if importlib.util.find_spec(m)]\n"
        "bad += [p for p in ('/src', '/root/.cache/pip', '/tmp/.cache') if os.path.exists(p)]\n"
        "for root, dirs, _ in os.walk(sys.prefix):\n"
        "    bad += [os.path.join(root, d) for d in dirs if d in ('tests', 'test')\n"
        "            and 'site-packages' in root]\n"
        "import dualgrasp, service\n"
        "print('\\n'.join(bad))\n"
    )
    found = _run(
        [
            "docker",
            "run",
            "--rm",
            "--name",
            f"{PROJECT}-probe",
            "--network",
            "none",
            image,
            "/opt/venv/bin/python",
            "-c",
            probe,
        ]
    ).stdout.split()
    assert found == []


@pytest.mark.parametrize("cpus", ["1", None])
def test_workers_follow_the_cpu_quota(image: str, cpus: str | None) -> None:
    """DUALGRASP_WORKERS=0 (the default) counts CPUs by the CFS quota (`--cpus`), not
    only by the cpuset: on this 2-CPU machine `--cpus 1` must give one worker."""
    available = len(os.sched_getaffinity(0))
    if available < 2:
        pytest.skip("needs 2 CPUs to tell a quota from the cpuset")
    limit = ["--cpus", cpus] if cpus else []
    probe = "from service.settings import Settings; print(Settings.from_env().workers)"
    out = _run(
        ["docker", "run", "--rm", "--network", "none", *limit, image,
         "/opt/venv/bin/python", "-c", probe]
    ).stdout.strip()  # fmt: skip
    assert out == (cpus or str(available))


def test_1_up_healthy_within_30_s(stack: Stack, client: httpx.Client) -> None:
    assert stack.inspect("{{.State.Health.Status}}") == "healthy"
    assert stack.up_to_healthy_s <= HEALTHY_WITHIN_S
    assert client.get("/healthz").status_code == 200
    assert client.get("/readyz").status_code == 200


def test_2_contacts_equal_the_library_in_process(client: httpx.Client, sample_png: bytes) -> None:
    r = client.post("/v1/grasp", content=sample_png, headers={"Content-Type": "image/png"})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["found"] is True and len(doc["contacts"]) == 4
    _assert_same_grasp(doc, dualgrasp.plan_grasp_from_image(sample_png))

    boundary = _part_boundary(720)
    r = client.post("/v1/grasp", json={"boundary": boundary})
    assert r.status_code == 200, r.text
    _assert_same_grasp(r.json(), dualgrasp.plan_grasp_from_boundary(boundary))


@pytest.mark.parametrize(
    ("body", "content_type", "status", "code"),
    [
        (b"these bytes are no image at all", "application/octet-stream", 415, "unsupported_image"),
        (_png_declaring(50_000, 50_000), "image/png", 413, "image_too_large"),
        (b'{"boundary": [[0, 0], [10, 0],', "application/json", 400, "malformed_json"),
    ],
    ids=["not-an-image", "declares-2.5-gigapixels", "malformed-json"],
)
def test_3_bad_input_is_problem_json(
    client: httpx.Client, body: bytes, content_type: str, status: int, code: str
) -> None:
    r = client.post("/v1/grasp", content=body, headers={"Content-Type": content_type})
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    problem = r.json()
    assert problem["status"] == status
    assert problem["code"] == code


def test_3_still_healthy_after_bad_inputs(stack: Stack, client: httpx.Client) -> None:
    # A health check that started after the bad requests (test_3_bad_input_*) must pass.
    since = time.time()
    deadline = time.monotonic() + 20
    fresh: list[dict[str, Any]] = []
    while time.monotonic() < deadline and not fresh:
        time.sleep(0.5)
        fresh = [e for e in stack.health_log() if _docker_time(e["Start"]) > since]
    assert fresh, "no health check ran within 20 s"
    assert fresh[-1]["ExitCode"] == 0, fresh[-1]
    assert stack.inspect("{{.State.Health.Status}} {{.RestartCount}}") == "healthy 0"


def _docker_time(stamp: str) -> float:
    """Docker's RFC 3339 time (nanoseconds, ``Z``) -> epoch seconds."""
    micro = re.sub(r"(\.\d{6})\d+", r"\1", stamp).replace("Z", "+00:00")
    return datetime.fromisoformat(micro).timestamp()


def test_4_worker_killed_with_sigkill_next_request_succeeds(
    stack: Stack, client: httpx.Client, sample_png: bytes
) -> None:
    workers = _worker_pids(stack)
    assert workers, "no worker process found in the container"
    victim = workers[0]
    stack.exec("sh", "-c", f"kill -9 {victim}")
    deadline = time.monotonic() + 10
    while victim in _worker_pids(stack) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert victim not in _worker_pids(stack), "the killed worker is still there"

    r = client.post("/v1/grasp", content=sample_png, headers={"Content-Type": "image/png"})
    assert r.status_code == 200, r.text
    _assert_same_grasp(r.json(), dualgrasp.plan_grasp_from_image(sample_png))
    # The pool is whole again and the container was not restarted to get there.
    deadline = time.monotonic() + 30
    while len(_worker_pids(stack)) < len(workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert len(_worker_pids(stack)) == len(workers)
    assert stack.inspect("{{.RestartCount}}") == "0"


def test_5_non_root_and_read_only_root(stack: Stack) -> None:
    assert stack.inspect("{{.HostConfig.ReadonlyRootfs}}") == "true"
    uids = stack.exec(
        "/opt/venv/bin/python",
        "-c",
        "import os\n"
        "for p in filter(str.isdigit, os.listdir('/proc')):\n"
        "    try:\n"
        "        line = [l for l in open('/proc/%s/status' % p) if l.startswith('Uid:')][0]\n"
        "    except OSError:\n"
        "        continue\n"
        "    print(p, *line.split()[1:])\n",
    ).stdout.splitlines()
    server = next(line.split() for line in uids if line.split()[0] == "1")
    assert server[1:] == [str(UID)] * 4, server  # real, effective, saved, filesystem
    assert all(line.split()[1:] == [str(UID)] * 4 for line in uids), uids

    for path in ("/opt/venv/intruder", "/etc/intruder", "/intruder"):
        denied = stack.exec("sh", "-c", f": > {path}", check=False)
        assert denied.returncode != 0 and "Read-only file system" in denied.stderr, path
    assert stack.exec("sh", "-c", ": > /tmp/spool-check && rm /tmp/spool-check").returncode == 0


def test_5_opencv_pixel_limit_equals_the_service_limit(stack: Stack) -> None:
    # compose.yaml copies DUALGRASP_MAX_PIXELS into OPENCV_IO_MAX_IMAGE_PIXELS (an alias);
    # the server's environment at exec, which its workers inherit, must carry both.
    environ = stack.exec("sh", "-c", "tr '\\0' '\\n' < /proc/1/environ").stdout.splitlines()
    env = dict(line.split("=", 1) for line in environ if "=" in line)
    assert env["OPENCV_IO_MAX_IMAGE_PIXELS"] == env["DUALGRASP_MAX_PIXELS"] == "40000000"


def test_6_stop_with_request_in_flight_completes_and_exits_0(
    stack: Stack, client: httpx.Client, request: pytest.FixtureRequest
) -> None:
    # Slow but valid, within every default limit but the time limit and the boundary
    # limit (the stack runs with 30 s and 10^6 points): the boundary of a 40-megapixel gear
    # (670 000 points) is traced and fitted point by point.
    slow = _gear_image(6000, 6600, teeth=1000)
    headers = {"Content-Type": "image/png"}
    t = time.monotonic()
    warm = client.post("/v1/grasp", content=slow, headers=headers)
    duration = time.monotonic() - t
    assert warm.status_code == 200, warm.text
    _say(request.config, f"slow request ({len(slow) / 1e6:.1f} MB PNG): {duration:.2f} s")

    def post_and_clock() -> tuple[httpx.Response, float]:
        response = client.post("/v1/grasp", content=slow, headers=headers)
        return response, time.time()

    since = time.time()
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        inflight = pool.submit(post_and_clock)
        # Stop while the computation runs: as soon as the pool reports a busy worker.
        deadline = time.monotonic() + duration
        while client.get("/readyz").json().get("busy", 0) < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not inflight.done(), "the request finished before the stop; use a slower one"
        stop_started = time.monotonic()
        stack.compose("stop")
        stop_s = time.monotonic() - stop_started
        r, answered_at = inflight.result(timeout=60)
    _say(request.config, f"compose stop with a request in flight: {stop_s:.1f} s")

    # The engine's own record of the SIGTERM, to be sure it reached the server before the
    # answer did (compose takes a moment to start; the request could have won the race).
    events = _run(
        [
            "docker",
            "events",
            "--since",
            f"{since:.3f}",
            "--until",
            f"{time.time():.3f}",
            "--filter",
            f"container={stack.container}",
            "--filter",
            "event=kill",
            "--format",
            "{{.TimeNano}} {{.Actor.Attributes.signal}}",
        ]
    ).stdout.split("\n")
    kills = [line.split() for line in events if line.strip()]
    assert kills and kills[0][1] == "15", kills  # SIGTERM first, and no SIGKILL after it
    assert all(signal == "15" for _, signal in kills), kills
    assert int(kills[0][0]) / 1e9 < answered_at, "SIGTERM came after the answer"

    assert r.status_code == 200, r.text
    assert r.json()["contacts"] == warm.json()["contacts"]
    assert stack.inspect("{{.State.Status}} {{.State.ExitCode}} {{.State.OOMKilled}}") == (
        "exited 0 false"
    )
