"""End to end on a one-node Docker Swarm: deploy/stack.yaml, HAProxy, failures under load.

Runs whenever ``docker info`` answers (marker ``docker``). A swarm is initialised only when
none is active, and left at the end only then. The stack runs two replicas (one CPU, so one
worker each) behind the dualgrasp-lb balancer on a free loopback port, with a queue of 4
per replica; the scenarios put a bounded load on loopback (at most a few hundred small
requests at concurrency 4) and count every answer that is not a 200:

- baseline throughput with two replicas, then one (printed; docs/benchmarks.md reports it);
- one replica killed (SIGKILL) mid-run: no failed request; time until two are healthy;
- ``docker service update --force`` (a rolling restart) mid-run: no failed request;
- a burst of 48 concurrent requests, more than every queue holds: only 200 and 503
  answers, and no replica restarted (healthchecks are liveness, not readiness).

Everything the module made (stack, its services, containers, network, images, and the swarm
itself when it made it) is removed at the end, also when a step fails.
"""

from __future__ import annotations

import json
import socket
import threading
import time
import uuid
import warnings
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from tests.docker_support import Images, clean_env, docker_unavailable, run, say

# Builds an image, starts a Swarm and rolls an update: minutes, not the default limit.
pytestmark = [pytest.mark.docker, pytest.mark.timeout(1800)]
pytest_plugins = ["tests.docker_fixtures"]

_reason = docker_unavailable()
if _reason is not None:
    _banner = (
        "SWARM END-TO-END TESTS NOT RUN (tests/test_swarm.py): "
        f"{_reason}. The stack, its balancer and rolling updates are UNTESTED."
    )
    warnings.warn(_banner, stacklevel=1)
    pytest.skip(_banner, allow_module_level=True)

import cv2  # noqa: E402
import httpx  # noqa: E402
import numpy as np  # noqa: E402

STACK = f"dge2e{uuid.uuid4().hex[:8]}"
SERVICE = f"{STACK}_dualgrasp"
CONCURRENCY = 4
QUEUE_SIZE = 4
READY_WITHIN_S = 90.0


def _part_png() -> bytes:
    img = np.full((400, 600), 230, np.uint8)
    outline = np.array([[90, 80], [420, 48], [510, 180], [360, 200], [390, 340], [120, 320]])
    cv2.fillPoly(img, [outline.astype(np.int32)], 40)
    cv2.circle(img, (240, 160), 24, 230, -1)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bytes(buf.tobytes())


PNG = _part_png()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Swarm:
    port: int
    url: str
    made_swarm: bool
    notes: list[str] = field(default_factory=list)

    def tasks(self) -> list[dict[str, Any]]:
        """Containers of the service on this node: id, health, start time."""
        ids = run(
            ["docker", "ps", "-q", "--filter", f"label=com.docker.swarm.service.name={SERVICE}"]
        ).stdout.split()
        if not ids:
            return []
        out = json.loads(run(["docker", "inspect", *ids]).stdout)
        return [
            {
                "id": c["Id"],
                "health": (c["State"].get("Health") or {}).get("Status"),
                "running": c["State"]["Running"],
            }
            for c in out
        ]

    def healthy(self) -> list[str]:
        return [t["id"] for t in self.tasks() if t["running"] and t["health"] == "healthy"]

    def service_tasks(self) -> list[str]:
        """Every task swarm ever made for the service (a restart adds one)."""
        return run(["docker", "service", "ps", "-q", SERVICE]).stdout.split()

    def lb_ready(self) -> bool:
        try:
            return httpx.get(self.url + "/readyz", timeout=2).status_code == 200
        except httpx.TransportError:
            return False

    def wait(self, what: str, predicate: Any, timeout: float = READY_WITHIN_S) -> float:
        t0 = time.monotonic()
        while not predicate():
            assert time.monotonic() - t0 < timeout, f"timed out waiting for {what}"
            time.sleep(0.2)
        return time.monotonic() - t0

    def replicas_ready(self, n: int) -> bool:
        """n healthy replicas, and the balancer sends to them."""
        return len(self.healthy()) == n and self.lb_ready()


class Load:
    """Requests at a fixed concurrency until ``total`` are done or :meth:`stop`."""

    def __init__(self, url: str, total: int, concurrency: int = CONCURRENCY) -> None:
        self.url = url
        self.total = total
        self.statuses: Counter[str] = Counter()
        self.failures: list[str] = []
        self._next = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.threads = [threading.Thread(target=self._worker) for _ in range(concurrency)]
        self.started = time.monotonic()
        self.elapsed = 0.0
        for t in self.threads:
            t.start()

    def _take(self) -> bool:
        with self._lock:
            if self._stop.is_set() or self._next >= self.total:
                return False
            self._next += 1
            return True

    def _worker(self) -> None:
        with httpx.Client(base_url=self.url, timeout=60) as c:
            while self._take():
                try:
                    r = c.post("/v1/grasp", content=PNG, headers={"Content-Type": "image/png"})
                    status = str(r.status_code)
                    if r.status_code != 200 or r.json().get("found") is not True:
                        self.failures.append(f"{r.status_code} {r.text[:200]}")
                except httpx.HTTPError as exc:
                    status = type(exc).__name__
                    self.failures.append(f"{status}: {exc}")
                with self._lock:
                    self.statuses[status] += 1

    @property
    def done(self) -> int:
        return sum(self.statuses.values())

    def stop(self) -> None:
        self._stop.set()

    def join(self, timeout: float = 300) -> Load:
        for t in self.threads:
            t.join(timeout)
        self.elapsed = time.monotonic() - self.started
        return self

    @property
    def rate(self) -> float:
        return self.done / self.elapsed if self.elapsed else 0.0


@pytest.fixture(scope="module")
def swarm(docker_images: Images, request: pytest.FixtureRequest) -> Iterator[Swarm]:
    state = run(["docker", "info", "--format", "{{.Swarm.LocalNodeState}}"]).stdout.strip()
    if state not in ("inactive", "active"):
        pytest.skip(f"the engine's swarm is {state!r}: neither free nor usable")
    made = state == "inactive"
    gwbridge_before = _network_exists("docker_gwbridge")
    if made:
        init = run(["docker", "swarm", "init"], check=False)
        if init.returncode != 0:  # several addresses: name the default route's
            addr = run(
                ["sh", "-c", "ip -4 route get 1 | sed -n 's/.* src \\([0-9.]*\\).*/\\1/p'"]
            ).stdout.strip()
            run(["docker", "swarm", "init", "--advertise-addr", addr])
    port = _free_port()
    sw = Swarm(port=port, url=f"http://127.0.0.1:{port}", made_swarm=made)
    env = clean_env(
        DUALGRASP_IMAGE=docker_images.service,
        DUALGRASP_LB_IMAGE=docker_images.lb,
        DUALGRASP_PUBLISH_PORT=str(port),
        DUALGRASP_REPLICAS="2",
        DUALGRASP_QUEUE_SIZE=str(QUEUE_SIZE),
    )
    failed_before = request.session.testsfailed
    try:
        t0 = time.monotonic()
        run(["docker", "stack", "deploy", "--prune", "-c", "deploy/stack.yaml", STACK], env=env)
        sw.wait("two healthy replicas behind the balancer", lambda: sw.replicas_ready(2))
        say(request.config, f"stack deploy -> 2 healthy replicas behind HAProxy: "
                            f"{time.monotonic() - t0:.1f} s")  # fmt: skip
        yield sw
    finally:
        if request.session.testsfailed > failed_before:
            for svc in (SERVICE, f"{STACK}_lb"):
                logs = run(["docker", "service", "logs", "--tail", "40", svc], check=False)
                say(
                    request.config, f"{svc} log (tail):\n{logs.stdout[-3000:]}{logs.stderr[-2000:]}"
                )
        _remove_stack()
        if made:
            run(["docker", "swarm", "leave", "--force"], check=False)
            if not gwbridge_before and _network_exists("docker_gwbridge"):
                run(["docker", "network", "rm", "docker_gwbridge"], check=False)
            state = run(["docker", "info", "--format", "{{.Swarm.LocalNodeState}}"]).stdout
            assert state.strip() == "inactive"


def _network_exists(name: str) -> bool:
    return run(["docker", "network", "inspect", name], check=False).returncode == 0


def _remove_stack() -> None:
    run(["docker", "stack", "rm", STACK], check=False)
    label = f"label=com.docker.stack.namespace={STACK}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        left = run(["docker", "ps", "-aq", "--filter", label], check=False).stdout.split()
        nets = run(["docker", "network", "ls", "-q", "--filter", label], check=False).stdout.split()
        if not left and not nets:
            break
        if nets and not left:
            run(["docker", "network", "rm", *nets], check=False)
        time.sleep(0.5)
    assert not run(["docker", "service", "ls", "-q", "--filter", label]).stdout.split()
    assert not run(["docker", "ps", "-aq", "--filter", label]).stdout.split()
    assert not run(["docker", "network", "ls", "-q", "--filter", label]).stdout.split()


# ------------------------------------------------------------------------------ steps


def test_1_stack_runs_hardened_replicas(swarm: Swarm) -> None:
    spec = json.loads(run(["docker", "service", "inspect", SERVICE]).stdout)[0]["Spec"]
    c = spec["TaskTemplate"]["ContainerSpec"]
    assert c["ReadOnly"] is True and c["User"] == "10001:10001"
    assert c["CapabilityDrop"] == ["ALL"]
    assert spec["EndpointSpec"]["Mode"] == "dnsrr"
    assert spec["TaskTemplate"]["Resources"]["Limits"]["NanoCPUs"] == 10**9
    assert spec["UpdateConfig"]["Order"] == "start-first"
    ready = httpx.get(swarm.url + "/readyz", timeout=5).json()
    assert ready["workers"] == 1  # DUALGRASP_WORKERS=0 followed the 1-CPU limit


def test_2_killed_replica_costs_no_request(swarm: Swarm, request: pytest.FixtureRequest) -> None:
    load = Load(swarm.url, total=300)
    swarm.wait("a third of the load", lambda: load.done >= 100, timeout=120)
    victim = swarm.healthy()[0]
    run(["docker", "kill", victim])
    # While the load goes on: until swarm has replaced it and the balancer uses both.
    recovered = swarm.wait(
        "two healthy replicas again",
        lambda: victim not in swarm.healthy() and swarm.replicas_ready(2),
    )
    load.join()
    say(request.config, f"docker kill of a replica mid-run: {load.done} requests, "
                        f"{len(load.failures)} failed {dict(load.statuses)}; "
                        f"kill -> 2 healthy: {recovered:.1f} s")  # fmt: skip
    assert load.done == 300
    assert load.failures == []


def test_3_rolling_update_costs_no_request(swarm: Swarm, request: pytest.FixtureRequest) -> None:
    before = set(swarm.healthy())
    load = Load(swarm.url, total=3000)  # stopped when the update is over
    swarm.wait("some load", lambda: load.done >= 50, timeout=120)
    t0 = time.monotonic()
    run(["docker", "service", "update", "--force", "--detach", SERVICE])

    def updated() -> bool:
        fmt = "{{if .UpdateStatus}}{{.UpdateStatus.State}}{{end}}"
        out = run(["docker", "service", "inspect", "--format", fmt, SERVICE]).stdout
        return out.strip() == "completed" and swarm.replicas_ready(2)

    swarm.wait("the rolling update", updated, timeout=180)
    took = time.monotonic() - t0
    time.sleep(1.0)
    load.stop()
    load.join()
    after = set(swarm.healthy())
    say(request.config, f"docker service update --force mid-run ({took:.1f} s): {load.done} "
                        f"requests, {len(load.failures)} failed {dict(load.statuses)}")  # fmt: skip
    assert before.isdisjoint(after)  # both replicas were replaced
    assert load.done > 100
    assert load.failures == []


def test_4_burst_over_every_queue_gives_200_or_503_and_restarts_nothing(
    swarm: Swarm, request: pytest.FixtureRequest
) -> None:
    tasks_before = set(swarm.service_tasks())
    containers_before = set(swarm.healthy())
    load = Load(swarm.url, total=240, concurrency=48)
    load.join()
    say(request.config, f"burst of 48 concurrent (capacity 2 x (1 + {QUEUE_SIZE})): "
                        f"{dict(load.statuses)}")  # fmt: skip
    assert set(load.statuses) <= {"200", "503"}, load.failures[:5]
    assert load.statuses["503"] > 0, "the burst did not fill the queues"
    assert load.statuses["200"] > 0
    # Busy is not dead: liveness stayed green, nothing was restarted or replaced.
    time.sleep(6)  # one more healthcheck period
    assert set(swarm.service_tasks()) == tasks_before
    assert set(swarm.healthy()) == containers_before


def test_5_throughput_of_two_replicas_and_one(swarm: Swarm, request: pytest.FixtureRequest) -> None:
    swarm.wait("two replicas taking work", lambda: swarm.replicas_ready(2))
    Load(swarm.url, total=20).join()  # warm both
    two = Load(swarm.url, total=300).join()
    run(["docker", "service", "scale", "--detach", f"{SERVICE}=1"])
    swarm.wait("one replica", lambda: swarm.replicas_ready(1) and len(swarm.tasks()) == 1)
    one = Load(swarm.url, total=300).join()
    load = Path("/proc/loadavg").read_text().split()[0]
    say(request.config, f"throughput at concurrency {CONCURRENCY}: 2 replicas "
                        f"{two.rate:.1f} req/s, 1 replica {one.rate:.1f} req/s "
                        f"(ratio {two.rate / one.rate:.2f}; load average {load})")  # fmt: skip
    assert two.failures == [] and one.failures == []
