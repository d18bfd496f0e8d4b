"""Load benchmark of the HTTP service, next to the library's in-process time.

Starts ``python -m service`` on 127.0.0.1 (a first process), loads it from this one (a
second process) with wrk when installed (``apt-get install wrk``), else an httpx async
client, and prints requests/s and p50/p99 latency at 1, 8 and 64 concurrent connections
for:

- ``POST /v1/grasp`` with a 600 x 600 PNG of a part (generated here);
- ``GET /healthz`` of the same app: the framework's ceiling;

beside the library's own time for the same image in this process (``plan_grasp_from_image``)
and the worker's whole job (parse, plan, encode: :func:`service.jobs.run_job`), so the
service's overhead is a ratio. The in-process figures are taken under the workers' own
settings (one OpenCV thread, one BLAS thread: :func:`service.pool.worker_env`): with the
defaults this process would plan on both cores where a worker plans on one, and the
difference would be counted as the service's. The workers' own time for the requests of
the 1-connection run (``compute_ms`` of the access log) is printed too: latency minus that,
measured at the same moment, is what the service adds, whatever else loads the machine.
Every run is bounded by ``--duration``. Figures are for this machine only; nothing here
is asserted.

    python bench/bench_service.py [--duration 5] [--loader auto|wrk|httpx] [--workers N]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.pool import worker_env  # noqa: E402  (light: no numpy yet)

# The workers' thread settings, before numpy and OpenCV load (see the docstring).
for _key, _value in worker_env(40_000_000).items():
    if _key.endswith("_NUM_THREADS"):
        os.environ[_key] = _value

import cv2  # noqa: E402

import dualgrasp  # noqa: E402
from service.jobs import Job, run_job  # noqa: E402
from tests.service_support import encode, part_image  # noqa: E402

CONCURRENCY = (1, 8, 64)

_WRK_SCRIPT = """
wrk.method = "{method}"
{body}
done = function(summary, latency, requests)
  local e = summary.errors
  io.write(string.format(
    "JSON {{\\"requests\\": %d, \\"duration_us\\": %d, \\"p50_us\\": %d, \\"p99_us\\": %d, " ..
    "\\"errors\\": %d, \\"non2xx\\": %d}}\\n",
    summary.requests, summary.duration, latency:percentile(50), latency:percentile(99),
    e.connect + e.read + e.write + e.timeout, e.status))
end
"""


def in_process(png: bytes, runs: int) -> dict[str, float]:
    """Median time (ms) of the library alone and of the worker's whole job."""
    cv2.setNumThreads(1)  # as service._worker does
    job = Job("image", png, {}, None, "json", False, 40_000_000, 100_000)
    for _ in range(5):
        dualgrasp.plan_grasp_from_image(png)
        run_job(job)
    plan, whole = [], []
    for _ in range(runs):
        t = time.perf_counter()
        dualgrasp.plan_grasp_from_image(png)
        plan.append(time.perf_counter() - t)
        t = time.perf_counter()
        run_job(job)
        whole.append(time.perf_counter() - t)
    return {"library_ms": statistics.median(plan) * 1e3, "job_ms": statistics.median(whole) * 1e3}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(port: int, workers: int | None, log: Path) -> subprocess.Popen[bytes]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGRASP_")}
    env.update({"DUALGRASP_HOST": "127.0.0.1", "DUALGRASP_PORT": str(port)})
    if workers:
        env["DUALGRASP_WORKERS"] = str(workers)
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service"], cwd=ROOT, env=env, stdout=out, stderr=out
        )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                return proc
        except httpx.TransportError:
            pass
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.kill()
    raise SystemExit("the service did not start:\n" + log.read_text())


def load_wrk(url: str, method: str, body: Path | None, conc: int, seconds: float) -> dict[str, Any]:
    lua = _WRK_SCRIPT.format(
        method=method,
        body=(
            f'wrk.headers["Content-Type"] = "image/png"\n'
            f'local f = io.open("{body}", "rb"); wrk.body = f:read("*all"); f:close()'
            if body
            else ""
        ),
    )
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as f:
        f.write(lua)
    try:
        out = subprocess.run(
            ["wrk", "-t", str(min(conc, 2)), "-c", str(conc), "-d", f"{max(1, round(seconds))}s",
             "--timeout", "30s", "-s", f.name, url],
            capture_output=True, text=True, timeout=seconds + 60, check=True,
        ).stdout  # fmt: skip
    finally:
        os.unlink(f.name)
    line = next(x for x in out.splitlines() if x.startswith("JSON "))
    r = json.loads(line[5:])
    return {
        "rps": r["requests"] / (r["duration_us"] / 1e6),
        "p50_ms": r["p50_us"] / 1e3,
        "p99_ms": r["p99_us"] / 1e3,
        "errors": r["errors"] + r["non2xx"],
        "requests": r["requests"],
    }


async def _load_httpx(
    url: str, method: str, body: bytes | None, conc: int, seconds: float
) -> dict[str, Any]:
    limits = httpx.Limits(max_connections=conc, max_keepalive_connections=conc)
    latencies: list[float] = []
    errors = 0
    headers = {"content-type": "image/png"} if body else {}
    async with httpx.AsyncClient(limits=limits, timeout=30) as client:

        async def one_client(deadline: float) -> None:
            nonlocal errors
            while time.perf_counter() < deadline:
                t = time.perf_counter()
                try:
                    r = await client.request(method, url, content=body, headers=headers)
                    ok = r.status_code == 200
                except httpx.HTTPError:
                    ok = False
                latencies.append(time.perf_counter() - t)
                errors += not ok

        start = time.perf_counter()
        await asyncio.gather(*(one_client(start + seconds) for _ in range(conc)))
        elapsed = time.perf_counter() - start
    latencies.sort()
    return {
        "rps": len(latencies) / elapsed,
        "p50_ms": latencies[len(latencies) // 2] * 1e3,
        "p99_ms": latencies[min(len(latencies) - 1, int(len(latencies) * 0.99))] * 1e3,
        "errors": errors,
        "requests": len(latencies),
    }


def worker_times(log: Path, skip_lines: int) -> dict[str, float]:
    """Medians (ms) over the grasp lines of the access log after ``skip_lines``: the
    workers' ``compute_ms`` and the server's ``duration_ms``."""
    compute, duration = [], []
    for line in log.read_text().splitlines()[skip_lines:]:
        try:
            d = json.loads(line)
        except ValueError:
            continue
        if d.get("route") == "/v1/grasp" and d.get("compute_ms") is not None:
            compute.append(d["compute_ms"])
            duration.append(d["duration_ms"])
    if not compute:
        return {"compute_ms": float("nan"), "duration_ms": float("nan")}
    return {"compute_ms": statistics.median(compute), "duration_ms": statistics.median(duration)}


def log_lines(log: Path) -> int:
    return len(log.read_text().splitlines())


def load(loader: str, url: str, method: str, png: bytes | None, png_path: Path | None,
         conc: int, seconds: float) -> dict[str, Any]:  # fmt: skip
    if loader == "wrk":
        return load_wrk(url, method, png_path, conc, seconds)
    return asyncio.run(_load_httpx(url, method, png, conc, seconds))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=5.0, help="seconds per run")
    parser.add_argument("--loader", choices=("auto", "wrk", "httpx"), default="auto")
    parser.add_argument("--workers", type=int, default=0, help="0: the service default")
    parser.add_argument("--runs", type=int, default=200, help="in-process repetitions")
    args = parser.parse_args()
    loader = args.loader
    if loader == "auto":
        loader = "wrk" if shutil.which("wrk") else "httpx"

    png = encode(part_image(600))  # the same part as the service tests
    base = in_process(png, args.runs)
    load1 = os.getloadavg()[0]
    print(f"machine: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, load average {load1:.2f} before the run; "
          f"loader: {loader}")  # fmt: skip
    print(f"600x600 PNG ({len(png)} bytes), in this process:")
    print(f"  library plan_grasp_from_image  median {base['library_ms']:.2f} ms")
    print(f"  worker job (plan + JSON)       median {base['job_ms']:.2f} ms")

    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        png_path = Path(tmp) / "part.png"
        png_path.write_bytes(png)
        server_log = Path(tmp) / "server.log"
        proc = start_server(port, args.workers or None, server_log)
        try:
            workers = int(httpx.get(f"http://127.0.0.1:{port}/readyz").json()["workers"])
            rows = []
            for name, method, path, body in (
                ("healthz", "GET", "/healthz", None),
                ("grasp", "POST", "/v1/grasp", png),
            ):
                url = f"http://127.0.0.1:{port}{path}"
                for conc in CONCURRENCY:
                    load(loader, url, method, body, png_path if body else None, conc, 1.0)
                    skip = log_lines(server_log)
                    r = load(loader, url, method, body, png_path if body else None, conc,
                             args.duration)  # fmt: skip
                    rows.append((name, conc, r))
                    if name == "grasp" and conc == 1:
                        time.sleep(0.2)  # the last access lines
                        served = worker_times(server_log, skip)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(60)

    ideal_rps = workers * 1e3 / base["job_ms"]
    print(f"\nservice: {workers} workers, {args.duration:g} s per run")
    print(f"{'endpoint':<10}{'conns':>6}{'req/s':>10}{'p50 ms':>10}{'p99 ms':>10}{'errors':>8}")
    for name, conc, r in rows:
        print(f"{name:<10}{conc:>6}{r['rps']:>10.0f}{r['p50_ms']:>10.2f}{r['p99_ms']:>10.2f}"
              f"{r['errors']:>8}")  # fmt: skip
    grasp = {conc: r for name, conc, r in rows if name == "grasp"}
    health = {conc: r for name, conc, r in rows if name == "healthz"}
    print("\nratios:")
    print(f"  grasp p50 at 1 conn / library in-process   "
          f"{grasp[1]['p50_ms'] / base['library_ms']:.2f}x "
          f"(+{grasp[1]['p50_ms'] - base['library_ms']:.2f} ms per request)")  # fmt: skip
    print(f"  grasp p50 at 1 conn / worker job in-process "
          f"{grasp[1]['p50_ms'] / base['job_ms']:.2f}x")  # fmt: skip
    print(f"  grasp p50 at 1 conn - workers' compute_ms p50 in that run "
          f"+{grasp[1]['p50_ms'] - served['compute_ms']:.2f} ms "
          f"(compute {served['compute_ms']:.2f} ms, server duration "
          f"{served['duration_ms']:.2f} ms)")  # fmt: skip
    for conc in CONCURRENCY[1:]:
        print(f"  grasp req/s at {conc} conns / ideal ({workers} x 1/job) "
              f"{grasp[conc]['rps'] / ideal_rps:.2f}  (ideal {ideal_rps:.0f} req/s)")  # fmt: skip
    print(f"  healthz req/s / grasp req/s at 8 conns     "
          f"{health[8]['rps'] / grasp[8]['rps']:.1f}x")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
