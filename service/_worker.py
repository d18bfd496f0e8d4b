"""Main loop of one worker process: receive a job on the pipe, answer, repeat.

Kept free of heavy imports at module level: the ``spawn`` start method imports this
module in a fresh interpreter, and the environment (thread counts, OpenCV's pixel limit)
must be in place before numpy and OpenCV load.
"""

from __future__ import annotations

import os
import signal
from multiprocessing.connection import Connection
from typing import Any

__all__ = ["worker_main"]

_PR_SET_PDEATHSIG = 1


def worker_main(conn: Connection, env: dict[str, str]) -> None:
    """Serve jobs from ``conn`` until it closes or sends ``None``.

    Parameters
    ----------
    conn : Connection
        This worker's end of its private pipe to the pool.
    env : dict
        Environment defaults to apply before the library is imported.
    """
    # The pool decides when a worker stops. A Ctrl-C in the terminal (SIGINT to the whole
    # process group) must not cut a computation in flight, nor a SIGTERM sent to every
    # process of a group (systemd's default): it stops the worker only once the job it
    # holds is answered.
    state = {"busy": False, "stop": False}

    def on_sigterm(signum: int, frame: object) -> None:
        if not state["busy"]:
            raise SystemExit(0)
        state["stop"] = True

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, on_sigterm)
    _die_with_parent()
    for key, value in env.items():
        os.environ.setdefault(key, value)

    from .jobs import run_job

    _warm_up()
    conn.send(("ready", os.getpid()))
    while not state["stop"]:
        try:
            message = conn.recv()
            if message == "ping":  # the pool checks an idle worker before giving it work
                conn.send("pong")
                continue
            job = _receive_job(conn, message)
        except (EOFError, OSError):
            return  # the pool is gone
        if job is None:
            return
        state["busy"] = True
        reply = run_job(job)
        try:
            conn.send(reply)
        except OSError:
            return
        state["busy"] = False


def _receive_job(conn: Connection, message: object) -> Any:
    """The job announced by ``message``: ``("job", job without its bytes, n)`` is followed
    by ``n`` messages of raw bytes, the body and the mask (see WorkerPool._round_trip);
    None (the pool's stop) stays None."""
    if not (isinstance(message, tuple) and len(message) == 3 and message[0] == "job"):
        return None
    _, job, count = message
    parts = [conn.recv_bytes() for _ in range(count)]
    import dataclasses

    return dataclasses.replace(
        job, data=parts[0] if parts else b"", mask=parts[1] if len(parts) > 1 else None
    )


def _warm_up() -> None:
    """Import the library (and OpenCV) now, so the first request does not pay for it."""
    import dualgrasp  # noqa: F401

    try:
        import cv2

        # Parallelism comes from the worker processes; OpenCV's own threads would only
        # oversubscribe the CPUs.
        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover - opencv is a hard dependency of dualgrasp
        pass


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this worker if the service process dies without closing it.

    A pipe EOF stops an idle worker; this also stops one stuck in a computation.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
