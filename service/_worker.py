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
    _capture_stderr()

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
        _current["request_id"] = getattr(job, "request_id", None)
        reply = run_job(job)
        _drain_stderr()  # what the job wrote is logged under its request
        _current["request_id"] = None
        try:
            conn.send(reply)
        except OSError:
            return
        state["busy"] = False


#: The request whose job runs now, for the log lines the libraries write meanwhile.
_current: dict[str, str | None] = {"request_id": None}
#: A line the worker writes to its own standard error after each job; the reader thread
#: answers it (``_drained``) once every line written before it has been logged, so that
#: a job's last lines carry its request id, not the next job's or none.
_DRAIN = "\x00dualgrasp-drained"
_drained: dict[str, Any] = {}
#: How long a job's end waits for its lines (s): a pipe's round trip takes microseconds;
#: a reader stalled longer (a machine out of CPU) only costs the lines' ids.
_DRAIN_WAIT_S = 1.0


def _drain_stderr() -> None:
    """Wait until the reader thread has logged every line written to fd 2 so far."""
    event = _drained.get("event")
    if event is None:
        return  # standard error is not captured
    event.clear()
    try:
        os.write(2, (_DRAIN + "\n").encode())
    except OSError:  # pragma: no cover - the pipe is gone
        return
    event.wait(_DRAIN_WAIT_S)


def _capture_stderr() -> None:
    """Everything written to this process's standard error becomes a JSON log line.

    The native libraries write their warnings straight to file descriptor 2 (libpng's
    "libpng warning: tEXt: CRC error", OpenCV's "[ WARN:0@...]", libtiff's), and so do
    Python's warnings (numpy's RuntimeWarning); between the service's JSON lines they
    broke every log parser. Descriptor 2 becomes a pipe, read by a thread that writes
    each line as ``{"logger": "dualgrasp.worker", "msg": ..., "request_id": ...}`` (the
    request being computed when it was written) to the real standard error; Python's
    warnings go through :mod:`logging` to the same place. The thread's reads release the
    GIL, and so do the libraries' writes (OpenCV's calls run without it), so a full pipe
    cannot deadlock the worker.
    """
    import logging
    import threading

    from .log import JsonFormatter

    try:
        real = os.fdopen(os.dup(2), "w", buffering=1, encoding="utf-8", errors="replace")
        read_end, write_end = os.pipe()
        os.dup2(write_end, 2)
        os.close(write_end)
    except OSError:  # pragma: no cover - no stderr at all: nothing to capture
        return
    handler = logging.StreamHandler(real)
    handler.setFormatter(JsonFormatter())
    log = logging.getLogger("dualgrasp.worker")
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.propagate = False
    logging.captureWarnings(True)
    warnings_log = logging.getLogger("py.warnings")
    warnings_log.addHandler(handler)
    warnings_log.propagate = False

    drained = threading.Event()

    def pump() -> None:
        with os.fdopen(read_end, "r", encoding="utf-8", errors="replace") as lines:
            for line in lines:
                text = line.rstrip()
                mark = text.endswith(_DRAIN)
                if mark:  # (after a native write's unterminated tail, if any)
                    text = text[: -len(_DRAIN)].rstrip()
                if text:
                    log.warning(
                        text,
                        extra={"request_id": _current["request_id"], "source": "stderr"},
                    )
                if mark:
                    drained.set()

    threading.Thread(target=pump, name="dualgrasp-stderr", daemon=True).start()
    _drained["event"] = drained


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
