"""A small pool of worker processes, one job per worker at a time, that heals itself.

Why not ``concurrent.futures.ProcessPoolExecutor``: it cannot stop one stuck worker (a
timed-out future keeps its process busy), and one dead worker breaks the whole executor.
Here every worker is a ``spawn``-ed process with a private pipe, so the pool can:

- time one computation out and ``SIGKILL`` exactly the process that holds it (504);
- notice a worker that died (killed, crashed in native code) by the pipe's EOF or the
  process sentinel, fail only the request it held (503 ``worker_lost``) and start a
  replacement;
- bound the queue of requests waiting for a worker (503 ``queue_full`` at once beyond it).

The event loop never blocks on a pipe: once a worker is ready, its end of the pipe is an
asyncio stream, so a job is written and its reply read by the loop itself, without
blocking. (It used to be a round trip in an executor thread: two more thread wake-ups per
request, each of which can wait for a scheduler slice on a busy 2-core machine.) Process
start-up is awaited in a thread.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import dataclasses
import logging
import multiprocessing
import os
import pickle
import socket
import struct
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.reduction import ForkingPickler
from typing import Any, Literal, TypeVar

from ._worker import worker_main
from .jobs import Job, Reply
from .problems import ProblemError

__all__ = ["PoolStats", "WorkerPool", "worker_env"]

log = logging.getLogger("dualgrasp.service.pool")

T = TypeVar("T")
Outcome = Literal["ok", "timeout", "died", "unsent"]
State = Literal["starting", "idle", "busy", "dead"]

#: Longest wait between attempts to start a worker that keeps failing to start (s).
_MAX_BACKOFF_S = 30.0
#: Consecutive failed starts, with no worker alive, after which the pool gives up.
MAX_START_FAILURES = 5
#: An idle worker is pinged before it is given work once it has been idle this long (s):
#: one that has just answered is known to be alive, one left alone may have hung
#: (SIGSTOP, a stuck page-in, a debugger) and would cost a request its whole timeout.
PING_AFTER_S = 0.5
#: A worker that does not answer a ping within this (s) is replaced. A live worker answers
#: in well under a millisecond; the margin is for a machine loaded far beyond its cores.
PING_TIMEOUT_S = 2.0
#: Idle workers are also pinged in the background this often (s), so /readyz and the
#: metrics see a hung worker before any request does.
CHECK_EVERY_S = 5.0
#: A body crosses the pipe in pieces of this size (bytes): the transport then holds at
#: most one piece of it beyond the body itself.
_PIECE_BYTES = 1 << 20


@dataclass(frozen=True, slots=True)
class PoolStats:
    """A snapshot for ``/readyz`` and ``/metrics``."""

    size: int
    idle: int
    busy: int
    starting: int
    waiting: int
    queue_size: int
    restarts: dict[str, int]
    jobs: dict[str, int]
    closing: bool

    @property
    def can_take_work(self) -> bool:
        """A new request would be served (now, or after a wait within the queue bound)."""
        if self.closing:
            return False
        if self.idle > 0:
            return True
        return self.idle + self.busy > 0 and self.waiting < self.queue_size


class _Worker:
    """One process and the parent's end of its pipe."""

    __slots__ = (
        "conn",
        "exited",
        "idle_since",
        "pid",
        "proc",
        "reader",
        "sentinel",
        "state",
        "writer",
    )

    def __init__(self, proc: Any, conn: Connection) -> None:
        self.proc = proc
        self.conn = conn
        self.pid: int = proc.pid
        self.sentinel: int = proc.sentinel
        self.state: State = "starting"
        self.exited = False
        self.idle_since = 0.0  # the event loop's clock
        # The pipe as an asyncio stream, once the worker is ready (see _open_stream).
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None


class WorkerPool:
    """Worker processes behind a bounded queue.

    Parameters
    ----------
    size : int
        Number of worker processes.
    queue_size : int
        Requests that may wait for a free worker; beyond it :meth:`run` raises 503.
    timeout_s : float
        Time limit of one computation (s).
    startup_timeout_s : float
        Time a new worker may take to import the library and report ready (s).
    env : dict, optional
        Environment defaults applied in each worker before the library is imported.
    target : callable, optional
        The worker's main function (``worker_main``); replaceable for tests of the pool
        itself.
    on_fatal : callable, optional
        Called once when :data:`MAX_START_FAILURES` starts in a row failed and no worker
        is alive: the pool cannot heal, and the process should exit non-zero so that a
        supervisor (Docker's restart policy, systemd) starts it afresh.
    """

    def __init__(
        self,
        size: int,
        *,
        queue_size: int,
        timeout_s: float,
        startup_timeout_s: float = 60.0,
        env: dict[str, str] | None = None,
        target: Callable[[Connection, dict[str, str]], None] = worker_main,
        on_fatal: Callable[[], None] | None = None,
    ) -> None:
        if size < 1:
            raise ValueError("size must be >= 1")
        self.size = size
        self.queue_size = queue_size
        self.timeout_s = timeout_s
        self.startup_timeout_s = startup_timeout_s
        self._env = dict(env or {})
        self._target = target
        self._on_fatal = on_fatal
        self.backoff_s = 0.5  # first retry delay after a failed start, doubled each time
        self._ctx = multiprocessing.get_context("spawn")
        self._workers: set[_Worker] = set()
        self._idle: collections.deque[_Worker] = collections.deque()
        self._waiters: collections.deque[asyncio.Future[_Worker]] = collections.deque()
        self._tasks: set[asyncio.Task[Any]] = set()
        self._restarts: collections.Counter[str] = collections.Counter()
        self._jobs: collections.Counter[str] = collections.Counter()
        self._failures = 0  # consecutive start-up failures, for the back-off
        self._gave_up = False
        self._closing = False
        self._cut: asyncio.Future[None] | None = None  # set: running requests are answered
        self._watcher: asyncio.Task[None] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        # Start-ups (one per worker, each waits for its ready message) and the final joins;
        # requests need no thread (the pipes are asyncio streams).
        self._threads = ThreadPoolExecutor(
            max_workers=2 * size + 1, thread_name_prefix="dualgrasp-pool"
        )

    # ------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Start every worker and wait until each reports ready.

        Raises
        ------
        RuntimeError
            No worker became ready within ``startup_timeout_s``.
        """
        self._loop = asyncio.get_running_loop()
        self._cut = self._loop.create_future()
        for _ in range(self.size):
            self._spawn()
        await asyncio.wait(set(self._tasks), timeout=self.startup_timeout_s + 5)
        if not self._idle:
            raise RuntimeError("no worker process became ready")
        self._watcher = self._loop.create_task(self._watch())

    def begin_close(self) -> None:
        """Take no new work and answer every waiting request now (503 ``shutting_down``).

        The first step of a stop (SIGTERM): a request still queued would only be cut when
        the graceful timeout runs out, so it is refused at once, with ``Retry-After``, for
        its client or balancer to send elsewhere. Running jobs go on. Idempotent.
        """
        self._closing = True
        while self._waiters:
            fut = self._waiters.popleft()
            if not fut.done():
                fut.set_exception(
                    ProblemError(
                        "shutting_down",
                        "the service is stopping; this request was still queued and was "
                        "not started (safe to retry elsewhere)",
                    )
                )

    def cut_running(self) -> None:
        """Answer every request whose job is still running with 503 ``shutting_down``.

        For the end of the graceful timeout: each client gets a problem document instead
        of a cut connection; the workers themselves are stopped by :meth:`close`.
        """
        self.begin_close()
        if self._cut is not None and not self._cut.done():
            self._cut.set_result(None)

    async def close(self, grace_s: float) -> None:
        """Take no new work, let running jobs finish for up to ``grace_s``, stop workers."""
        self.begin_close()
        if self._watcher is not None:
            self._watcher.cancel()
        running = {t for t in self._tasks if not t.done()}
        if running:
            await asyncio.wait(running, timeout=grace_s)
        for w in list(self._workers):
            if w.state == "idle":
                with contextlib.suppress(OSError):
                    w.conn.send(None)
            elif w.state in ("busy", "starting"):
                with contextlib.suppress(OSError, ValueError):
                    w.proc.kill()  # past the grace period: its round trip then sees EOF
        running = {t for t in self._tasks if not t.done()}
        if running:
            await asyncio.wait(running, timeout=2.0)
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(self._threads, self._join_all, 2.0)
        for w in list(self._workers):
            if self._loop is not None:
                self._loop.remove_reader(w.sentinel)
            self._retire(w, None)
            self._reap(w, retries=0)
        self._threads.shutdown(wait=False, cancel_futures=True)

    def _join_all(self, timeout_s: float) -> None:
        for w in list(self._workers):
            with contextlib.suppress(ValueError):
                w.proc.join(timeout_s)

    def stats(self) -> PoolStats:
        states = collections.Counter(w.state for w in self._workers)
        return PoolStats(
            size=self.size,
            idle=states["idle"],
            busy=states["busy"],
            starting=states["starting"],
            waiting=sum(1 for f in self._waiters if not f.done()),
            queue_size=self.queue_size,
            restarts=dict(self._restarts),
            jobs=dict(self._jobs),
            closing=self._closing,
        )

    @property
    def alive(self) -> bool:
        """Started, and serving or healing (replacing workers); False once it gave up."""
        return self._loop is not None and not self._gave_up

    def pids(self) -> list[int]:
        """Process ids of the live workers (for operators and tests)."""
        return sorted(w.pid for w in self._workers if w.state != "dead")

    # ------------------------------------------------------------------ requests

    async def run(self, job: Job) -> Reply:
        """Run ``job`` on a worker and return its reply.

        Raises
        ------
        ProblemError
            ``queue_full``, ``not_ready`` or ``shutting_down`` (503) before the job
            starts; ``timeout`` (504) or ``worker_lost`` (503) after.
        """
        # A job the pipe refused was never started: safe to hand to another worker.
        for _ in range(self.size + 1):
            worker = await self._acquire()
            task = self._track(self._execute(worker, job))
            outcome, reply = await self._outcome(task)
            if outcome == "ok" and reply is not None:
                return reply
            if outcome == "timeout":
                raise ProblemError(
                    "timeout",
                    f"the computation ran past the limit of {self.timeout_s:g} s; "
                    "its worker was replaced",
                )
            if outcome == "died":
                raise ProblemError(
                    "worker_lost", "the worker process died while computing this request"
                )
        raise ProblemError("worker_lost", "no worker process could take the request")

    async def _outcome(
        self, task: asyncio.Task[tuple[Outcome, Reply | None]]
    ) -> tuple[Outcome, Reply | None]:
        """The job's outcome; a cancelled caller leaves the job running (its worker is not
        killed for it); :meth:`cut_running` answers the caller first."""
        if self._cut is None:
            return await asyncio.shield(task)
        pending: set[asyncio.Future[Any]] = {task, self._cut}
        await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
        if not task.done():
            raise ProblemError(
                "shutting_down",
                "the service stopped before this computation finished (graceful timeout); "
                "safe to retry elsewhere",
            )
        return task.result()

    async def _acquire(self) -> _Worker:
        if self._closing:
            raise ProblemError("shutting_down", "the service is stopping")
        while self._idle:
            worker = self._idle.popleft()
            if worker.state == "idle" and not worker.exited:
                worker.state = "busy"
                if self._loop is None or self._loop.time() - worker.idle_since <= PING_AFTER_S:
                    return worker
                if await self._checked(worker):
                    return worker
                if self._closing:
                    raise ProblemError("shutting_down", "the service is stopping")
        if sum(1 for f in self._waiters if not f.done()) >= self.queue_size:
            raise ProblemError(
                "queue_full",
                f"all {self.size} workers are busy and {self.queue_size} requests are "
                "already waiting",
            )
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[_Worker] = loop.create_future()
        self._waiters.append(fut)
        # No deadline of its own: the queue is bounded and every job ahead ends within
        # ``timeout_s``; a pool that cannot start workers fails its waiters (see
        # _await_ready).
        try:
            return await fut  # re-raises not_ready / shutting_down
        except asyncio.CancelledError:
            if fut.done() and not fut.cancelled():
                self._release(fut.result())  # assigned just as the client went away
            raise
        finally:
            with contextlib.suppress(ValueError):
                self._waiters.remove(fut)

    async def _checked(self, worker: _Worker) -> bool:
        """Ping a worker taken for work; False (and it is being replaced) if it is hung.

        The ping runs as a task of its own: a caller cancelled meanwhile (its client went
        away) must not leave a pong unread in the pipe for the next job, so the worker is
        released only once the ping is over.
        """
        task = self._track(self._ping(worker))
        try:
            return await asyncio.shield(task)
        except asyncio.CancelledError:
            task.add_done_callback(
                lambda t: self._release(worker) if not t.cancelled() and t.result() else None
            )
            raise

    async def _ping(self, worker: _Worker) -> bool:
        """True if the worker answers a ping within PING_TIMEOUT_S; else it is retired."""
        reader, writer = worker.reader, worker.writer
        ok = False
        if reader is not None and writer is not None and not worker.exited:
            payload = ForkingPickler.dumps("ping")
            try:
                async with asyncio.timeout(PING_TIMEOUT_S):
                    writer.write(_header(len(payload)) + payload)
                    await writer.drain()
                    (size,) = struct.unpack("!i", await reader.readexactly(4))
                    ok = pickle.loads(await reader.readexactly(size)) == "pong"
            except (TimeoutError, asyncio.IncompleteReadError, ConnectionError, OSError):
                ok = False
            except Exception:  # pragma: no cover - protocol violation
                ok = False
        if not ok:
            log.warning("worker %d did not answer a ping within %g s", worker.pid, PING_TIMEOUT_S)
            self._retire(worker, "hung" if not worker.exited else "died")
        return ok

    async def _watch(self) -> None:
        """Ping the workers left idle, every CHECK_EVERY_S, and replace hung ones."""
        assert self._loop is not None
        while not self._closing:
            await asyncio.sleep(CHECK_EVERY_S)
            now = self._loop.time()
            for worker in list(self._idle):  # close() cancels this task first
                if worker.state != "idle" or worker.exited:
                    continue
                if now - worker.idle_since < CHECK_EVERY_S:
                    continue
                with contextlib.suppress(ValueError):
                    self._idle.remove(worker)
                worker.state = "busy"
                if await self._ping(worker):
                    self._release(worker)

    async def _execute(self, worker: _Worker, job: Job) -> tuple[Outcome, Reply | None]:
        try:
            outcome, reply = await self._round_trip(worker, job)
        except Exception:  # pragma: no cover - _round_trip catches what it expects
            log.exception("worker round trip failed")
            outcome, reply = "died", None
        self._jobs[outcome] += 1
        if outcome == "ok":
            self._release(worker)
        else:
            self._retire(worker, "timeout" if outcome == "timeout" else "died")
        if reply is not None and reply.error_trace:
            log.error("worker error: %s", reply.error_trace.strip())
        return outcome, reply

    async def _round_trip(self, worker: _Worker, job: Job) -> tuple[Outcome, Reply | None]:
        """Send ``job`` and wait for the reply, on the event loop.

        The wire format is :class:`multiprocessing.connection.Connection`'s (a 4-byte
        big-endian length, then the pickle), which the worker reads and writes.
        """
        reader, writer = worker.reader, worker.writer
        if reader is None or writer is None or worker.exited:
            return "unsent", None
        # The job without its bytes, then the bytes as messages of their own, each written
        # from the request's buffer piece by piece (no pickled copy of an upload, and the
        # transport never buffers more than a piece of it): the worker's _receive_job.
        parts = [job.data] if job.mask is None else [job.data, job.mask]
        bare = dataclasses.replace(job, data=b"", mask=None)
        payload = ForkingPickler.dumps(("job", bare, len(parts)))
        try:
            writer.write(_header(len(payload)) + payload)
            for part in parts:
                writer.write(_header(len(part)))
                view = memoryview(part)
                for start in range(0, len(view), _PIECE_BYTES):
                    writer.write(view[start : start + _PIECE_BYTES])
                    await writer.drain()
            await writer.drain()
        except (ConnectionError, OSError):
            return "unsent", None
        try:
            async with asyncio.timeout(self.timeout_s):
                (size,) = struct.unpack("!i", await reader.readexactly(4))
                if size == -1:  # Connection's header of a message over 2 GiB
                    (size,) = struct.unpack("!Q", await reader.readexactly(8))
                data = await reader.readexactly(size)
        except TimeoutError:
            return "timeout", None
        except (asyncio.IncompleteReadError, ConnectionError, OSError):
            return "died", None
        try:
            reply = pickle.loads(data)
        except Exception:  # pragma: no cover - protocol violation
            return "died", None
        if not isinstance(reply, Reply):  # pragma: no cover - protocol violation
            return "died", None
        return "ok", reply

    # ------------------------------------------------------------------ workers

    def _spawn(self) -> None:
        if self._closing:
            return
        parent_conn, child_conn = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=self._target,
            args=(child_conn, self._env),
            name="dualgrasp-worker",
            daemon=True,
        )
        # Started from the event loop's thread: PR_SET_PDEATHSIG in the worker fires
        # when the *thread* that forked it ends, and this one lives as long as the pool.
        proc.start()
        child_conn.close()  # so the worker's death reads as EOF here
        worker = _Worker(proc, parent_conn)
        self._workers.add(worker)
        assert self._loop is not None
        self._loop.add_reader(worker.sentinel, self._on_exit, worker)
        self._track(self._await_ready(worker))

    async def _await_ready(self, worker: _Worker) -> None:
        loop = asyncio.get_running_loop()
        ready = await loop.run_in_executor(
            self._threads, _wait_ready, worker.conn, self.startup_timeout_s
        )
        if ready and worker.state == "starting":
            ready = await self._open_stream(worker)
        if worker.state != "starting":
            return
        if ready:
            self._failures = 0
            self._release(worker)
            return
        self._failures += 1
        log.error("worker %d did not start (attempt %d)", worker.pid, self._failures)
        self._retire(worker, "startup_failed")
        if not any(w.state in ("idle", "busy") for w in self._workers):
            # Nothing will serve the queue until a start succeeds: fail it now.
            while self._waiters:
                fut = self._waiters.popleft()
                if not fut.done():
                    fut.set_exception(
                        ProblemError("not_ready", "no worker process could be started")
                    )
            if self._failures >= MAX_START_FAILURES and self._on_fatal is not None:
                log.critical("%d worker starts failed in a row; giving up", self._failures)
                self._gave_up = True
                on_fatal, self._on_fatal = self._on_fatal, None
                on_fatal()

    async def _open_stream(self, worker: _Worker) -> bool:
        """The parent's end of the pipe (a Unix socket pair) as an asyncio stream.

        The stream owns a duplicate of the descriptor, which is non-blocking from now on
        (the flag is shared): after this only the stream reads and writes it, apart from
        the tiny stop message of :meth:`close`. False if it cannot be opened.
        """
        try:
            sock = socket.socket(fileno=os.dup(worker.conn.fileno()))
        except OSError:
            log.exception("worker %d: cannot open its pipe as a stream", worker.pid)
            return False
        try:
            worker.reader, worker.writer = await asyncio.open_unix_connection(sock=sock)
        except OSError:
            sock.close()
            log.exception("worker %d: cannot open its pipe as a stream", worker.pid)
            return False
        return True

    def _release(self, worker: _Worker) -> None:
        """Give a free worker to the oldest waiter, or park it as idle."""
        if worker.state == "dead":
            return
        if worker.exited:
            self._retire(worker, "died")
            return
        while self._waiters:
            fut = self._waiters.popleft()
            if not fut.done():
                worker.state = "busy"
                fut.set_result(worker)
                return
        worker.state = "idle"
        if self._loop is not None:
            worker.idle_since = self._loop.time()
        self._idle.append(worker)

    def _retire(self, worker: _Worker, reason: str | None) -> None:
        """Stop using ``worker`` for good and, unless closing, start its replacement.

        Called only when no round trip and no start-up thread uses the worker's pipe, so
        closing it is safe.
        """
        if worker.state == "dead":
            return
        worker.state = "dead"
        with contextlib.suppress(ValueError):
            self._idle.remove(worker)
        if not worker.exited:
            with contextlib.suppress(OSError, ValueError):
                worker.proc.kill()  # reaped by _on_exit when its sentinel fires
        if worker.writer is not None:
            worker.writer.close()
        worker.conn.close()
        if reason is None or self._closing:
            return
        self._restarts[reason] += 1
        log.warning("replacing worker %d (%s)", worker.pid, reason)
        delay = 0.0
        if self._failures:
            delay = min(_MAX_BACKOFF_S, self.backoff_s * 2 ** (self._failures - 1))
        assert self._loop is not None
        self._loop.call_later(delay, self._spawn)

    def _on_exit(self, worker: _Worker) -> None:
        """The process ended (sentinel readable): reap it; replace it if it was idle."""
        assert self._loop is not None
        self._loop.remove_reader(worker.sentinel)
        worker.exited = True
        self._reap(worker)
        # A busy worker's round trip, or a starting one's thread, sees the pipe's EOF and
        # retires it.
        if worker.state == "idle":
            self._retire(worker, "died")

    def _reap(self, worker: _Worker, retries: int = 20) -> None:
        """Collect the exit status (no zombie); the sentinel may fire just before it exists."""
        with contextlib.suppress(ValueError):  # already closed
            worker.proc.join(0)
            if worker.proc.exitcode is None:
                if retries > 0 and self._loop is not None:
                    self._loop.call_later(0.05, self._reap, worker, retries - 1)
                return
            worker.proc.close()
        self._workers.discard(worker)

    def _track(self, coro: Coroutine[Any, Any, T]) -> asyncio.Task[T]:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task


def _header(size: int) -> bytes:
    """:class:`multiprocessing.connection.Connection`'s length header."""
    return struct.pack("!i", size) if size <= 0x7FFFFFFF else struct.pack("!iQ", -1, size)


def _wait_ready(conn: Connection, timeout_s: float) -> bool:
    """True once the worker announced itself ready (in an executor thread)."""
    try:
        if not conn.poll(timeout_s):
            return False
        msg = conn.recv()
    except (EOFError, OSError):
        return False
    return isinstance(msg, tuple) and len(msg) == 2 and msg[0] == "ready"


def worker_env(max_pixels: int) -> dict[str, str]:
    """Environment defaults for the workers: one thread each, OpenCV's pixel limit."""
    env = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    env["OPENCV_IO_MAX_IMAGE_PIXELS"] = str(max_pixels)
    return env
