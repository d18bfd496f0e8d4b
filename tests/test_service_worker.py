"""One worker process's main loop (``service/_worker.py``), without the pool or a server.

Its own tests: a worker is spawned as the pool spawns it (``multiprocessing``, ``spawn``,
a private pipe) and spoken to by the test, message by message. Where the job itself
does not matter it is a probe of the test's own (``service.jobs.run_job`` replaced in the
worker before its loop starts), which reports what the worker handed it and writes to
the worker's standard error as a native library would. Every wait is for a fact (a
message, a file, the process's end) with a generous bound, never a fixed sleep.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import time
from collections.abc import Iterator
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import pytest

from service._worker import _receive_job, worker_main
from service.jobs import Job, Reply

CTX = multiprocessing.get_context("spawn")
WAIT_S = 30.0  # a bound on a loaded machine; the facts come in well under a second


def _job(**kw: Any) -> Job:
    fields: dict[str, Any] = {
        "kind": "boundary", "data": b"", "params": {}, "center_of_mass": None,
        "output": "json", "include_dual_points": False, "max_pixels": 10**7,
        "max_boundary_points": 10**5,
    }  # fmt: skip
    fields.update(kw)
    return Job(**fields)


def _probe(job: Job) -> Reply:
    """Stands for run_job in the worker: says what it was given, writes to fd 2 as a
    native library does, and warns as numpy does."""
    import warnings

    os.write(2, b"libfoo warning: bad CRC\n")
    warnings.warn("overflow in probe", RuntimeWarning, stacklevel=1)
    doc = {
        "data": job.data.decode(),
        "mask": None if job.mask is None else job.mask.decode(),
        "request_id": job.request_id,
        "env": {k: os.environ.get(k) for k in ("DUALGRASP_T_SET", "DUALGRASP_T_NEW")},
        "cv2_threads": __import__("cv2").getNumThreads(),
    }
    return Reply(ok=True, content=json.dumps(doc).encode())


def _stderr_to(path: str) -> None:
    """This process's standard error (fd 2) appended to the file ``path``."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    os.dup2(fd, 2)
    os.close(fd)


def _quick(job: Job) -> Reply:
    """Writes 200 lines naming its request to fd 2 as a native library does (more than
    the reader thread logs in the time the job takes to return), and returns at once."""
    for n in range(200):
        os.write(2, f"libfoo: line {n} of {job.request_id}\n".encode())
    return Reply(ok=True, content=b"{}")


def quick_worker(conn: Connection, env: dict[str, str], stderr_path: str) -> None:
    import service._worker
    import service.jobs

    # A drain that timed out instead of being answered would hold each job this long,
    # past the test's wait for the answer: the drain must be answered.
    service._worker._DRAIN_WAIT_S = 120.0

    _stderr_to(stderr_path)
    service.jobs.run_job = _quick  # type: ignore[assignment]
    worker_main(conn, env)


def probe_worker(conn: Connection, env: dict[str, str], stderr_path: str) -> None:
    """The worker with the probe for a job and its standard error going to a file."""
    import service.jobs

    _stderr_to(stderr_path)
    service.jobs.run_job = _probe  # type: ignore[assignment]
    worker_main(conn, env)


def middle(report: Connection) -> None:
    """A process that starts a worker, reports its pid, and waits to be killed."""
    parent, child = CTX.Pipe()
    proc = CTX.Process(target=worker_main, args=(child, {}), daemon=False)
    proc.start()
    child.close()
    assert parent.poll(WAIT_S)
    report.send(parent.recv())
    time.sleep(WAIT_S)


class Worker:
    def __init__(self, target: Any = worker_main, *args: Any) -> None:
        args = args or ({},)  # worker_main's env
        self.conn, child = CTX.Pipe()
        self.proc = CTX.Process(target=target, args=(child, *args), daemon=True)
        self.proc.start()
        child.close()
        assert self.conn.poll(WAIT_S), "the worker never said it was ready"
        self.ready = self.conn.recv()

    def ask(self, message: Any, *raw: bytes) -> Any:
        self.conn.send(message)
        for part in raw:
            self.conn.send_bytes(part)
        assert self.conn.poll(WAIT_S), "no answer"
        return self.conn.recv()

    def ended(self) -> int | None:
        self.proc.join(WAIT_S)
        return self.proc.exitcode


@pytest.fixture
def spawn() -> Iterator[Any]:
    made: list[Worker] = []

    def make(target: Any = worker_main, *args: Any) -> Worker:
        made.append(Worker(target, *args))
        return made[-1]

    yield make
    for w in made:
        if w.proc.is_alive():
            w.proc.kill()
        w.proc.join(WAIT_S)


def test_ready_ping_a_held_job_and_stop(spawn: Any, tmp_path: Path) -> None:
    """The pool's whole conversation with a real run_job: ready with its pid, a ping
    answered, a job answered (the tests' hold job: it answers once released), and the
    pool's None ends the process cleanly."""
    w = spawn()
    assert w.ready == ("ready", w.proc.pid)
    assert w.ask("ping") == "pong"
    token = str(tmp_path / "t1")
    (tmp_path / "t1.release").write_text("")
    reply = w.ask(("job", _job(kind="hold"), 1), token.encode())  # the body: its path
    assert isinstance(reply, Reply) and reply.ok
    assert json.loads(reply.content) == {"held": "t1", "pid": w.proc.pid}
    assert w.ask("ping") == "pong"  # still serving
    w.conn.send(None)
    assert w.ended() == 0


def test_the_job_gets_its_bytes_its_env_and_its_stderr_as_json(
    spawn: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The body and the mask follow the job as raw messages; the environment defaults
    apply where the pool's own environment is silent; what the job writes to fd 2, and
    Python's warnings, become JSON log lines naming the request."""
    monkeypatch.setenv("DUALGRASP_T_SET", "from the pool")
    monkeypatch.delenv("DUALGRASP_T_NEW", raising=False)
    err = tmp_path / "stderr.txt"
    env = {"DUALGRASP_T_SET": "default", "DUALGRASP_T_NEW": "default"}
    w = spawn(probe_worker, env, str(err))
    got = json.loads(w.ask(("job", _job(request_id="rid-7"), 2), b"body", b"mask").content)
    # One OpenCV thread: the parallelism is the pool's processes (the warm-up sets it).
    assert got.pop("cv2_threads") == 1
    assert got == {
        "data": "body",
        "mask": "mask",
        "request_id": "rid-7",
        "env": {"DUALGRASP_T_SET": "from the pool", "DUALGRASP_T_NEW": "default"},
    }
    got = json.loads(w.ask(("job", _job(request_id=None), 1), b"only a body").content)
    assert (got["data"], got["mask"], got["request_id"]) == ("only a body", None, None)
    got = json.loads(w.ask(("job", _job(data=b"stale"), 0)).content)
    assert (got["data"], got["mask"]) == ("", None)  # no raw parts: no body

    # The worker logs what a job wrote before it answers (_drain_stderr).
    docs = [json.loads(x) for x in err.read_text().splitlines()]  # every line is JSON
    native = [d for d in docs if d["msg"] == "libfoo warning: bad CRC"]
    assert [d["request_id"] for d in native] == ["rid-7", None, None]
    assert all(d["logger"] == "dualgrasp.worker" and d["source"] == "stderr" for d in native)
    assert all(d["level"] == "warning" for d in native)
    warned = [d for d in docs if "overflow in probe" in d["msg"]]
    assert warned and warned[0]["logger"] == "py.warnings"


def test_a_jobs_last_line_carries_its_request_id(spawn: Any, tmp_path: Path) -> None:
    """A line written to fd 2 just before a job returns is logged under that job's
    request, not the next one's and not none: the job's end waits for the reader."""
    err = tmp_path / "stderr.txt"
    w = spawn(quick_worker, {}, str(err))
    for i in range(30):
        assert w.ask(("job", _job(request_id=f"r{i}"), 0)).ok
    w.conn.send(None)
    assert w.ended() == 0
    docs = [json.loads(x) for x in err.read_text().splitlines()]
    lines = [(d["msg"], d["request_id"]) for d in docs if d["msg"].startswith("libfoo: line")]
    assert lines == [(f"libfoo: line {n} of r{i}", f"r{i}") for i in range(30) for n in range(200)]


def test_sigterm_stops_an_idle_worker_at_once(spawn: Any) -> None:
    w = spawn()
    os.kill(w.proc.pid, signal.SIGTERM)
    assert w.ended() == 0


def test_sigterm_and_sigint_never_cut_a_job_in_flight(spawn: Any, tmp_path: Path) -> None:
    """A Ctrl-C (SIGINT to the group) is ignored; a SIGTERM during a job lets the job
    finish and its answer go out, then the worker ends, cleanly."""
    w = spawn()
    os.kill(w.proc.pid, signal.SIGINT)
    assert w.ask("ping") == "pong"  # ignored
    token = tmp_path / "t2"
    w.conn.send(("job", _job(kind="hold"), 1))
    w.conn.send_bytes(str(token).encode())
    deadline = time.monotonic() + WAIT_S
    while not Path(str(token) + ".held").exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert Path(str(token) + ".held").exists()
    os.kill(w.proc.pid, signal.SIGINT)
    os.kill(w.proc.pid, signal.SIGTERM)
    Path(str(token) + ".release").write_text("")
    assert w.conn.poll(WAIT_S)
    reply = w.conn.recv()
    assert reply.ok and json.loads(reply.content)["held"] == "t2"
    assert w.ended() == 0


@pytest.mark.parametrize("how", ["eof", "unknown message"])
def test_the_pool_gone_or_a_stray_message_ends_the_worker(spawn: Any, how: str) -> None:
    w = spawn()
    if how == "eof":
        w.conn.close()
    else:
        w.conn.send(("job", "no count"))
    assert w.ended() == 0


def test_a_worker_dies_with_the_process_that_started_it() -> None:
    """Its parent killed outright (no pipe closed in order): Linux kills the worker too
    (PR_SET_PDEATHSIG), even one that would be stuck in a computation."""
    report, theirs = CTX.Pipe()
    mid = CTX.Process(target=middle, args=(theirs,), daemon=False)
    mid.start()
    try:
        assert report.poll(WAIT_S)
        kind, pid = report.recv()
        assert kind == "ready"
        os.kill(pid, signal.SIGSTOP)  # stuck: it reads no pipe, handles no signal
        os.kill(mid.pid, signal.SIGKILL)
        mid.join(WAIT_S)
        deadline = time.monotonic() + WAIT_S
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not _alive(pid)
    finally:
        if mid.is_alive():
            mid.kill()


def _alive(pid: int) -> bool:
    """Running, or stopped: not gone and not a zombie waiting to be reaped."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


class _Pipe:
    """The pool's end of the pipe, its raw parts scripted."""

    def __init__(self, *parts: bytes) -> None:
        self.parts = list(parts)

    def recv_bytes(self) -> bytes:
        return self.parts.pop(0)


@pytest.mark.parametrize(
    "message",
    [None, "ping", ("job", _job()), ("job", _job(), 1, 2), ("jobs", _job(), 0), ["job", _job(), 0]],
)
def test_only_a_job_announcement_is_a_job(message: object) -> None:
    assert _receive_job(_Pipe(b"x"), message) is None  # type: ignore[arg-type]


def test_a_job_announcement_takes_exactly_its_count_of_parts() -> None:
    pipe = _Pipe(b"body", b"mask", b"next message")
    job = _receive_job(pipe, ("job", _job(data=b"old"), 2))  # type: ignore[arg-type]
    assert (job.data, job.mask) == (b"body", b"mask") and pipe.parts == [b"next message"]
    job = _receive_job(_Pipe(), ("job", _job(data=b"old", mask=b"old"), 0))  # type: ignore[arg-type]
    assert (job.data, job.mask) == (b"", None)
