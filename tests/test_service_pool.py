"""The worker pool on its own (in this process's event loop, real worker processes)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest

from service.jobs import Job
from service.pool import MAX_START_FAILURES, WorkerPool
from service.problems import ProblemError
from tests.service_support import (
    Hold,
    ellipse_boundary,
    exiting_worker,
    flaky_worker,
    hold_job,
)

pytest_plugins = ["tests.service_fixtures"]
pytestmark = pytest.mark.anyio


def boundary_job(points: list[list[float]]) -> Job:
    return Job("boundary", json.dumps({"boundary": points}).encode(), {}, None, "json", False,
               10**9, 10**8)  # fmt: skip


@pytest.fixture
def hold(tmp_path: Path) -> Hold:
    """A job that keeps its worker until the test releases it."""
    return Hold(tmp_path, "held")


async def wait_for(predicate: object, what: str, timeout: float = 30.0) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not predicate():  # type: ignore[operator]
        assert loop.time() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.01)


async def test_replies_go_to_their_own_requests() -> None:
    pool = WorkerPool(2, queue_size=16, timeout_s=30)
    await pool.start()
    try:
        jobs = [boundary_job(ellipse_boundary(a=60.0 + 7 * i, b=40.0 + 3 * i)) for i in range(10)]
        replies = await asyncio.gather(*(pool.run(j) for j in jobs))
        centres = [json.loads(r.content)["quality"]["torque_scale"] for r in replies]
        assert centres == sorted(centres)  # each reply is its own ellipse's (growing sizes)
        assert len(set(centres)) == len(jobs)
        assert pool.stats().jobs == {"ok": len(jobs)}
    finally:
        await pool.close(5)
    assert pool.pids() == []


async def test_a_job_larger_than_the_pipes_buffer_crosses_whole() -> None:
    # The job is written by the event loop without blocking: what the socket does not take
    # at once follows as the worker reads. 8 MiB of JSON whitespace inside the document
    # must arrive byte for byte: the answer is the unpadded document's.
    points = ellipse_boundary(a=70.0, b=45.0)
    plain = boundary_job(points)
    padded = Job("boundary", b'{"boundary": ' + b" " * (8 << 20) + json.dumps(points).encode()
                 + b"}", {}, None, "json", False, 10**9, 10**8)  # fmt: skip
    pool = WorkerPool(1, queue_size=4, timeout_s=60)
    await pool.start()
    try:
        big, small = await pool.run(padded), await pool.run(plain)
        assert big.ok and small.ok, (big.code, big.detail)
        doc, ref = json.loads(big.content), json.loads(small.content)
        doc.pop("timings_ms"), ref.pop("timings_ms")
        assert doc == ref
        assert pool.stats().jobs == {"ok": 2}
    finally:
        await pool.close(5)


async def test_a_large_body_is_paced_by_the_pipe_not_buffered_whole(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A 6 MiB upload crosses to the worker piece by piece, each piece waiting for the
    pipe to take the last (``drain``): the transport never holds more than a piece of
    it beyond its own high-water mark, not a second copy of the whole body (the memory
    bound of ``DUALGRASP_MAX_INFLIGHT_BYTES`` counts each body once)."""
    from service import pool as pool_module

    held: list[int] = []
    write = asyncio.StreamWriter.write

    def record(self: asyncio.StreamWriter, data: Any) -> None:
        write(self, data)
        held.append(self.transport.get_write_buffer_size())

    monkeypatch.setattr(asyncio.StreamWriter, "write", record)
    points = ellipse_boundary(a=70.0, b=45.0)
    padded = Job("boundary", b'{"boundary": ' + b" " * (6 << 20) + json.dumps(points).encode()
                 + b"}", {}, None, "json", False, 10**9, 10**8)  # fmt: skip
    pool = WorkerPool(1, queue_size=4, timeout_s=60)
    await pool.start()
    try:
        reply = await pool.run(padded)
        assert reply.ok, (reply.code, reply.detail)
    finally:
        await pool.close(5)
    piece = pool_module._PIECE_BYTES
    assert len(held) >= (6 << 20) // piece  # the body went through the recorded writer
    assert max(held) <= 2 * piece, max(held)


async def test_a_pool_whose_workers_cannot_start_fails_start_and_leaves_nothing() -> None:
    pool = WorkerPool(2, queue_size=4, timeout_s=5, startup_timeout_s=20, target=exiting_worker)
    with pytest.raises(RuntimeError, match="no worker"):
        await pool.start()
    await pool.close(1)
    assert pool.pids() == []


def _record_respawn_delays(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The delays the pool asks of the event loop before each respawn, granted at once
    (a test does not wait out a back-off)."""
    loop = asyncio.get_running_loop()
    asked: list[float] = []
    call_later = loop.call_later

    def record(delay: float, callback: Any, *args: Any) -> Any:
        if getattr(callback, "__name__", "") == "_spawn":
            asked.append(delay)
            delay = 0.0
        return call_later(delay, callback, *args)

    monkeypatch.setattr(loop, "call_later", record)
    return asked


async def test_repeated_start_failures_fail_waiters_and_report_fatal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    marker = tmp_path / "broken"
    fatal = asyncio.Event()
    failed_when_fatal: list[int] = []

    def on_fatal() -> None:
        failed_when_fatal.append(pool.stats().restarts.get("startup_failed", 0))
        fatal.set()

    pool = WorkerPool(
        1,
        queue_size=4,
        timeout_s=5,
        env={"TEST_MARKER": str(marker)},
        target=flaky_worker,
        on_fatal=on_fatal,
    )
    await pool.start()
    asked = _record_respawn_delays(monkeypatch)
    try:
        assert pool.alive
        marker.touch()
        (pid,) = pool.pids()
        waiter = asyncio.ensure_future(pool.run(boundary_job(ellipse_boundary())))
        os.kill(pid, signal.SIGKILL)
        with pytest.raises(ProblemError) as err:
            await waiter
        assert err.value.code in ("not_ready", "worker_lost")
        await asyncio.wait_for(fatal.wait(), 60)
        stats = pool.stats()
        assert stats.idle + stats.busy == 0
        assert stats.restarts.get("startup_failed", 0) >= MAX_START_FAILURES
        # It gives up at the MAX_START_FAILURES-th failed start in a row, not one later,
        # and says so in the log (the operator's first clue).
        assert failed_when_fatal == [MAX_START_FAILURES]
        giving_up = [r for r in caplog.records if "giving up" in r.getMessage()]
        assert [r.levelname for r in giving_up] == ["CRITICAL"]
        assert giving_up[0].getMessage().startswith(f"{MAX_START_FAILURES} worker starts")
        assert not stats.can_take_work
        assert not pool.alive  # /healthz now fails: a supervisor should restart the process
        # The worker that died is replaced at once; each failed start is retried after
        # 0.5 s, then 1, 2, 4 s: a crash loop does not spin the CPU.
        assert asked[:MAX_START_FAILURES] == [0.0, 0.5, 1.0, 2.0, 4.0]
    finally:
        await pool.close(1)


async def test_a_cancelled_request_leaves_the_queue(hold: Hold) -> None:
    pool = WorkerPool(1, queue_size=1, timeout_s=60)
    await pool.start()
    try:
        held = asyncio.ensure_future(pool.run(hold_job(hold)))
        await wait_for(hold.held, "the worker to hold the job")
        queued = asyncio.ensure_future(pool.run(boundary_job(ellipse_boundary())))
        await wait_for(lambda: pool.stats().waiting == 1, "a request to queue")
        with pytest.raises(ProblemError) as err:
            await pool.run(boundary_job(ellipse_boundary()))
        assert err.value.code == "queue_full"
        queued.cancel()
        await wait_for(lambda: pool.stats().waiting == 0, "the queue to empty")
        again = asyncio.ensure_future(pool.run(boundary_job(ellipse_boundary())))
        hold.release()
        assert (await held).ok
        assert (await again).ok
        assert pool.stats().jobs == {"ok": 2}
    finally:
        await pool.close(5)


async def test_close_lets_a_running_job_finish(hold: Hold) -> None:
    pool = WorkerPool(1, queue_size=1, timeout_s=60)
    await pool.start()
    job = asyncio.ensure_future(pool.run(hold_job(hold)))
    await wait_for(hold.held, "the worker to hold the job")
    closing = asyncio.ensure_future(pool.close(60))
    await wait_for(lambda: pool.stats().closing, "the pool to close")
    with pytest.raises(ProblemError) as err:
        await pool.run(boundary_job(ellipse_boundary()))
    assert err.value.code == "shutting_down"
    assert not job.done()
    hold.release()
    assert (await job).ok
    await closing
    assert pool.pids() == []


@pytest.mark.parametrize("how", ["begin_close", "close"])
async def test_stopping_answers_every_queued_request_at_once(hold: Hold, how: str) -> None:
    """Queued requests are refused (shutting_down) the moment the stop begins, while the
    running job is still held: none waits for the grace period, none is left hanging."""
    pool = WorkerPool(1, queue_size=8, timeout_s=60)
    await pool.start()
    running = asyncio.ensure_future(pool.run(hold_job(hold)))
    await wait_for(hold.held, "the worker to hold the job")
    queued = [asyncio.ensure_future(pool.run(boundary_job(ellipse_boundary()))) for _ in range(5)]
    await wait_for(lambda: pool.stats().waiting == 5, "five requests to queue")
    if how == "begin_close":
        pool.begin_close()
        closing = None
    else:
        closing = asyncio.ensure_future(pool.close(60))
    done, _ = await asyncio.wait(queued, timeout=5)
    assert done == set(queued), "queued requests still waiting after the stop began"
    for q in queued:
        exc = q.exception()
        assert isinstance(exc, ProblemError) and exc.code == "shutting_down"
    assert pool.stats().waiting == 0
    assert not running.done()
    hold.release()
    assert (await running).ok
    await (closing or pool.close(5))
    assert pool.pids() == []


async def test_cut_running_answers_a_running_job_and_close_stops_its_worker(hold: Hold) -> None:
    pool = WorkerPool(1, queue_size=1, timeout_s=60)
    await pool.start()
    running = asyncio.ensure_future(pool.run(hold_job(hold)))
    await wait_for(hold.held, "the worker to hold the job")
    (pid,) = pool.pids()
    pool.cut_running()
    with pytest.raises(ProblemError) as err:
        await asyncio.wait_for(running, 5)
    assert err.value.code == "shutting_down"
    await pool.close(0.1)  # never released: the worker is killed past the grace
    assert pool.pids() == []
    with pytest.raises(ProcessLookupError):  # the process itself is gone (and reaped)
        os.kill(pid, 0)


async def test_a_hung_idle_worker_is_found_in_the_background(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 19: an idle worker that stops answering (SIGSTOP) is found by the pool's own
    pings, before any request, and the pool reports fewer live workers than its size while
    the replacement cannot start (here: it never can, so the state is stable)."""
    import service.pool as pool_module

    monkeypatch.setattr(pool_module, "CHECK_EVERY_S", 0.2)
    monkeypatch.setattr(pool_module, "PING_TIMEOUT_S", 0.5)
    marker = tmp_path / "no-more-starts"
    pool = WorkerPool(
        2, queue_size=4, timeout_s=30, env={"TEST_MARKER": str(marker)}, target=flaky_worker
    )
    pool.backoff_s = 30.0  # one failed restart, then a long wait: the count stays at 1 of 2
    await pool.start()
    victim = pool.pids()[0]
    try:
        marker.touch()
        os.kill(victim, signal.SIGSTOP)
        await wait_for(lambda: pool.stats().restarts.get("hung", 0) == 1, "the hung worker")
        await wait_for(lambda: victim not in pool.pids(), "the hung worker to be reaped")
        stats = pool.stats()
        assert stats.idle + stats.busy == 1 < stats.size
        assert stats.can_take_work  # degraded, still ready
        reply = await pool.run(boundary_job(ellipse_boundary()))
        assert reply.ok
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(victim, signal.SIGKILL)
        await pool.close(1)


@pytest.mark.parametrize(
    ("idle", "busy", "waiting", "queue_size", "closing", "takes"),
    [
        (1, 0, 0, 0, False, True),  # DUALGRASP_QUEUE_SIZE=0: an idle worker still serves
        (1, 1, 3, 3, False, True),  # an idle worker, whatever the queue
        (0, 2, 2, 3, False, True),  # all busy, room in the queue
        (0, 2, 3, 3, False, False),  # all busy, queue full: 503 queue_full, not ready
        (0, 0, 0, 3, False, False),  # no worker alive (replacements starting)
        (2, 0, 0, 3, True, False),  # stopping
    ],
)
def test_a_pool_takes_work_when_a_worker_is_idle_or_the_queue_has_room(
    idle: int, busy: int, waiting: int, queue_size: int, closing: bool, takes: bool
) -> None:
    # What /readyz reports (ready or 503 not_ready) and what a new request meets.
    from service.pool import PoolStats

    stats = PoolStats(size=2, idle=idle, busy=busy, starting=0, waiting=waiting,
                      queue_size=queue_size, restarts={}, jobs={}, closing=closing)  # fmt: skip
    assert stats.can_take_work is takes


async def test_a_caller_gone_during_the_ping_gives_its_worker_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A worker idle for a while is pinged before it gets a job; a caller that goes away
    # meanwhile must not take the worker with it: once the pong is read the worker is
    # free again, and the next request is served by it (no restart, no hang). The worker
    # is stopped (SIGSTOP) so that the ping is certainly still out when the caller leaves.
    import service.pool as pool_module

    monkeypatch.setattr(pool_module, "PING_AFTER_S", 0.0)  # every take is pinged
    pool = WorkerPool(1, queue_size=1, timeout_s=60)
    await pool.start()
    try:
        (pid,) = pool.pids()
        os.kill(pid, signal.SIGSTOP)
        try:
            caller = asyncio.ensure_future(pool.run(boundary_job(ellipse_boundary())))
            await wait_for(lambda: pool.stats().busy == 1, "the worker to be taken")
            caller.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await caller
        finally:
            os.kill(pid, signal.SIGCONT)
        reply = await asyncio.wait_for(pool.run(boundary_job(ellipse_boundary())), 20)
        assert reply.ok
        assert pool.pids() == [pid] and pool.stats().restarts.get("hung", 0) == 0
    finally:
        await pool.close(5)


async def test_an_idle_worker_that_dies_is_reaped_and_replaced() -> None:
    # No zombie is left behind: the dead process's exit status is collected at once (its
    # /proc entry goes), and a new worker takes its place.
    pool = WorkerPool(1, queue_size=1, timeout_s=60)
    await pool.start()
    try:
        (pid,) = pool.pids()
        os.kill(pid, signal.SIGKILL)
        await wait_for(lambda: not os.path.exists(f"/proc/{pid}"), "the dead worker to be reaped")
        await wait_for(lambda: pool.stats().idle == 1, "its replacement")
        assert pool.pids() != [pid] and pool.stats().restarts["died"] == 1
    finally:
        await pool.close(5)


class _Recorder:
    """Stands for a Connection: records what ``_send_bytes`` writes."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def _send(self, data: Any) -> None:
        self.sent.append(bytes(data) if isinstance(data, bytes) else b"<body>")


class _Body:
    """A body of ``n`` bytes that is never allocated (only its length is read)."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n


@pytest.mark.parametrize("size", [16385, 0x7FFFFFFF, 0x80000000, 1 << 40])
def test_a_bodys_length_header_is_the_one_the_workers_connection_reads(size: int) -> None:
    """The pool frames what it streams to a worker as multiprocessing.connection does
    (the worker reads it with ``Connection.recv_bytes``): a 4-byte big-endian length up
    to 2 GiB - 1, beyond it -1 and an 8-byte length. Compared with the standard
    library's own writer at the boundary and past it (bodies never allocated)."""
    from multiprocessing.connection import Connection

    from service.pool import _header

    recorder = _Recorder()
    Connection._send_bytes(recorder, _Body(size))  # type: ignore[arg-type]
    assert recorder.sent[-1] == b"<body>"
    assert _header(size) == b"".join(recorder.sent[:-1])


async def test_a_worker_whose_pipe_cannot_be_opened_is_logged(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """A worker whose pipe cannot be opened as a stream does not start, and the log says
    which and why (the start then fails as any other)."""

    async def refuse(*args: Any, **kwargs: Any) -> Any:
        raise OSError("no stream")

    monkeypatch.setattr(asyncio, "open_unix_connection", refuse)
    pool = WorkerPool(1, queue_size=4, timeout_s=5, startup_timeout_s=20)
    with caplog.at_level("ERROR", logger="service.pool"), pytest.raises(RuntimeError):
        await pool.start()
    await pool.close(1)
    assert any(
        "cannot open its pipe as a stream" in r.getMessage() and r.exc_info for r in caplog.records
    )


async def test_a_job_every_pipe_refuses_is_tried_once_more_than_there_are_workers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A job the pipe refused was never started, so it is handed to another worker: at
    most ``size + 1`` tries (here 2: the one worker, then its replacement), then
    ``worker_lost``."""
    from service import pool as pool_module

    tries = 0

    async def unsent(self: WorkerPool, worker: Any, job: Job) -> tuple[str, None]:
        nonlocal tries
        tries += 1
        return "unsent", None

    monkeypatch.setattr(pool_module.WorkerPool, "_round_trip", unsent)
    _record_respawn_delays(monkeypatch)
    pool = WorkerPool(1, queue_size=4, timeout_s=30)
    await pool.start()
    try:
        with pytest.raises(ProblemError) as info:
            await pool.run(boundary_job(ellipse_boundary(a=60.0, b=40.0)))
        assert info.value.code == "worker_lost"
        assert tries == 2
    finally:
        await pool.close(5)


async def test_a_worker_assigned_just_as_its_caller_goes_away_is_given_back() -> None:
    """A waiting request whose worker is handed to it in the same turn of the event loop
    as its client goes away (the cancellation arrives before the request resumes): the
    worker is released again, not kept busy for ever by a request that no longer
    exists. The only worker is taken by hand, handed over, and the waiter cancelled at
    once."""
    pool = WorkerPool(1, queue_size=2, timeout_s=30)
    await pool.start()
    try:
        worker = await pool._acquire()
        caller = asyncio.ensure_future(pool.run(boundary_job(ellipse_boundary())))
        await wait_for(lambda: pool.stats().waiting == 1, "the request to wait")
        pool._release(worker)  # the worker is the waiter's now ...
        caller.cancel()  # ... and its client is gone before it resumes
        with pytest.raises(asyncio.CancelledError):
            await caller
        assert pool.stats().idle == 1 and pool.stats().busy == 0
        reply = await asyncio.wait_for(pool.run(boundary_job(ellipse_boundary())), 20)
        assert reply.ok
    finally:
        await pool.close(5)


async def test_an_empty_job_on_a_lost_pipe_is_unsent_not_lost() -> None:
    """A job is "unsent" (never started: another worker may take it) when the pipe is
    found lost while it is written, also when its body is empty and nothing but length
    headers goes out (the final ``drain`` is then the only check): not "died", which
    would answer 503 ``worker_lost`` for a job no worker ever saw. A stand-in pipe whose
    transport is already lost."""
    from types import SimpleNamespace

    class LostWriter:
        def write(self, data: Any) -> None:  # a closing transport drops writes
            pass

        async def drain(self) -> None:
            raise ConnectionResetError("Connection lost")

    class EmptyReader:
        async def readexactly(self, n: int) -> bytes:
            raise asyncio.IncompleteReadError(b"", n)

    worker = SimpleNamespace(reader=EmptyReader(), writer=LostWriter(), exited=False)
    pool = WorkerPool(1, queue_size=1, timeout_s=5)
    empty = Job("image", b"", {}, None, "json", False, 10**9, 10**8)
    assert await pool._round_trip(worker, empty) == ("unsent", None)  # type: ignore[arg-type]
