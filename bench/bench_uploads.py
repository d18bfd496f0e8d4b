"""Memory under a burst of large uploads: is ``DUALGRASP_MAX_INFLIGHT_BYTES`` a true bound?

Starts ``python -m service`` on 127.0.0.1 and sends it ``--uploads`` (60) concurrent
uploads of a body just under the 20 MiB limit, in four kinds, a quarter each:

- ``declared``: ``Content-Length``, the body sent whole;
- ``chunked``: ``Transfer-Encoding: chunked``, in 1 MiB chunks;
- ``both``: ``Content-Length: 1`` and chunked (issue 19's bypass of the bound);
- ``slow``: ``Content-Length``, 2 MiB sent, then nothing (cut by the body deadline,
  ``DUALGRASP_BODY_TIMEOUT_S``, set to ``--body-timeout``).

The body is a real 64 x 64 PNG followed by padding, so an admitted upload goes all the
way to a worker (which decodes the picture and ignores what follows IEND). Meanwhile the
resident memory (VmRSS) of the main process and of its workers is sampled every 10 ms,
and the peak of the tree is printed against the bound

    DUALGRASP_MAX_INFLIGHT_BYTES + the workers' own peak + C,

where C is the main process's idle RSS plus 32 MiB (per-connection buffers of the
server, ~64 KiB each, the transport's one 1 MiB piece per worker pipe, the allocator's
slack), and the main process's RSS after the burst against its idle figure. Every socket
has a deadline, and the whole run one (``--max-seconds``). Figures are for this machine
only; nothing here is asserted (tests/test_service_hostile.py and
tests/test_service_overload.py check the behaviour).

    python bench/bench_uploads.py [--uploads 60] [--workers 2] [--inflight-mib 256]
"""

from __future__ import annotations

import argparse
import collections
import os
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
MIB = 1024 * 1024
#: The constant of the bound beyond the main process's idle RSS (see the docstring).
SLACK_BYTES = 32 * MIB


def png_with_padding(size: int) -> bytes:
    """A 64 x 64 grey PNG of a square, then an ancillary chunk padding it to ``size``."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return len(data).to_bytes(4, "big") + kind + data + crc.to_bytes(4, "big")

    rows = b"".join(
        b"\x00" + bytes(0 if 16 <= x < 48 and 16 <= y < 48 else 255 for x in range(64))
        for y in range(64)
    )
    ihdr = (64).to_bytes(4, "big") * 2 + bytes([8, 0, 0, 0, 0])
    head = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows))
    pad = size - len(head) - 12 - 12  # the padding chunk's and IEND's own 12 bytes
    return head + chunk(b"zzPD", b"\0" * pad) + chunk(b"IEND", b"")


def rss(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def children(pid: int) -> list[int]:
    out: list[int] = []
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            out += [int(p) for p in (task / "children").read_text().split()]
    except OSError:
        pass
    return out


def start(env: dict[str, str], port: int, log: Path) -> subprocess.Popen[bytes]:
    full = {k: v for k, v in os.environ.items() if not k.startswith("DUALGRASP_")}
    full.update(env, DUALGRASP_HOST="127.0.0.1", DUALGRASP_PORT=str(port))
    with open(log, "wb") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service"], cwd=ROOT, env=full, stdout=f, stderr=f
        )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                return proc
        except httpx.TransportError:
            pass
        time.sleep(0.05)
    proc.kill()
    raise SystemExit("the service did not start:\n" + log.read_text())


def send_watching(s: socket.socket, data: bytes) -> bool:
    """Send ``data`` in 256 KiB pieces, stopping as soon as the server has answered (as
    curl does: an early answer, 413 or 503, means the rest will not be read). False if
    it answered first."""
    view = memoryview(data)
    for i in range(0, len(view), 256 * 1024):
        if select.select([s], [], [], 0)[0]:
            return False
        s.sendall(view[i : i + 256 * 1024])
    return True


def upload(port: int, kind: str, body: bytes, statuses: list[str], timeout_s: float) -> None:
    head = b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n"
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as s:
            if kind in ("declared", "slow"):
                sent = body if kind == "declared" else body[: 2 * MIB]
                send_watching(s, head + b"Content-Length: %d\r\n\r\n" % len(body) + sent)
            else:
                framing = b"Transfer-Encoding: chunked\r\n"
                if kind == "both":
                    framing += b"Content-Length: 1\r\n"
                s.sendall(head + framing + b"\r\n")
                for i in range(0, len(body), MIB):
                    piece = body[i : i + MIB]
                    if not send_watching(s, b"%x\r\n" % len(piece) + piece + b"\r\n"):
                        break
                else:
                    s.sendall(b"0\r\n\r\n")
            reply = s.recv(64)
            statuses.append(f"{kind} {reply[9:12].decode() or 'closed'}")
    except OSError as exc:
        statuses.append(f"{kind} {type(exc).__name__}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--uploads", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--inflight-mib", type=int, default=256)
    ap.add_argument("--body-mib", type=float, default=19.5)
    ap.add_argument("--body-timeout", type=float, default=15.0)
    ap.add_argument("--max-seconds", type=float, default=120.0)
    args = ap.parse_args()
    inflight = args.inflight_mib * MIB
    body = png_with_padding(int(args.body_mib * MIB))
    with tempfile.TemporaryDirectory() as tmp:
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        proc = start(
            {
                "DUALGRASP_WORKERS": str(args.workers),
                "DUALGRASP_MAX_INFLIGHT_BYTES": str(inflight),
                "DUALGRASP_BODY_TIMEOUT_S": str(args.body_timeout),
                "DUALGRASP_TIMEOUT_S": "30",
                "DUALGRASP_LOG_LEVEL": "warning",
            },
            port,
            Path(tmp) / "server.log",
        )
        try:
            url = f"http://127.0.0.1:{port}"
            # Warm: one admitted upload each way, so the idle figure is a served process's.
            for kind in ("declared", "chunked"):
                upload(port, kind, body, [], 30)
            time.sleep(1.0)
            workers = children(proc.pid)
            idle_main = rss(proc.pid)
            idle_workers = sum(rss(w) for w in workers)
            peak = {"main": idle_main, "workers": idle_workers, "tree": idle_main + idle_workers}
            statuses: list[str] = []
            kinds = ["declared", "chunked", "both", "slow"]
            threads = [
                threading.Thread(
                    target=upload,
                    args=(port, kinds[i % 4], body, statuses, args.max_seconds / 2),
                    daemon=True,
                )
                for i in range(args.uploads)
            ]
            t0 = time.monotonic()
            for t in threads:
                t.start()
            while any(t.is_alive() for t in threads) and time.monotonic() - t0 < args.max_seconds:
                m = rss(proc.pid)
                w = sum(rss(p) for p in children(proc.pid))
                peak["main"] = max(peak["main"], m)
                peak["workers"] = max(peak["workers"], w)
                peak["tree"] = max(peak["tree"], m + w)
                time.sleep(0.01)
            elapsed = time.monotonic() - t0
            time.sleep(2.0)
            after_main = rss(proc.pid)
            ready = httpx.get(url + "/readyz", timeout=10).json()
        finally:
            proc.terminate()
            proc.wait(30)
    constant = idle_main + SLACK_BYTES
    bound = inflight + peak["workers"] + constant
    counts = collections.Counter(statuses)
    print(
        f"{args.uploads} uploads of {len(body) / MIB:.1f} MiB, {args.workers} workers, "
        f"DUALGRASP_MAX_INFLIGHT_BYTES = {inflight / MIB:.0f} MiB, burst {elapsed:.1f} s"
    )
    print("answers:", ", ".join(f"{k}: {n}" for k, n in sorted(counts.items())))
    print(f"idle RSS: main {idle_main / MIB:.0f} MiB, workers {idle_workers / MIB:.0f} MiB")
    print(
        f"peak RSS: main {peak['main'] / MIB:.0f} MiB, workers {peak['workers'] / MIB:.0f} MiB, "
        f"tree {peak['tree'] / MIB:.0f} MiB"
    )
    print(
        f"bound: inflight {inflight / MIB:.0f} + workers' peak {peak['workers'] / MIB:.0f} + "
        f"C {constant / MIB:.0f} (main idle {idle_main / MIB:.0f} + {SLACK_BYTES // MIB}) = "
        f"{bound / MIB:.0f} MiB; tree peak / bound = {peak['tree'] / bound:.2f}; "
        f"main peak - main idle = {(peak['main'] - idle_main) / MIB:.0f} MiB "
        f"({(peak['main'] - idle_main) / inflight:.2f} x the inflight bound)"
    )
    print(
        f"after: main {after_main / MIB:.0f} MiB ({(after_main - idle_main) / MIB:+.0f} MiB "
        f"from idle); upload bytes held {ready.get('upload_bytes_held')}"
    )


if __name__ == "__main__":
    main()
