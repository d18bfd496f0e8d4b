"""Prometheus metrics of one service process, in a registry of its own.

Request counters and latency histograms are updated by the request middleware; the pool's
gauges (queue depth, busy workers) and restart counts are read from the pool at scrape
time, so they are never stale.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import prometheus_client
from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Histogram,
    generate_latest,
)
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric

from .pool import PoolStats

__all__ = ["CONTENT_TYPE", "Metrics"]

CONTENT_TYPE = CONTENT_TYPE_LATEST

_LATENCY_BUCKETS = (
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
)  # fmt: skip
_TESTED_BUCKETS = (4, 8, 16, 32, 64, 128, 256, 512, 1024, 4096, 16384)


class _PoolCollector:
    """Pool gauges, computed when Prometheus scrapes."""

    def __init__(self, stats: Callable[[], PoolStats | None]) -> None:
        self._stats = stats

    def collect(self) -> Iterator[Metric]:
        s = self._stats()
        if s is None:
            return
        yield GaugeMetricFamily("dualgrasp_pool_workers", "Worker processes configured.", s.size)
        yield GaugeMetricFamily("dualgrasp_pool_workers_busy", "Workers computing.", s.busy)
        yield GaugeMetricFamily("dualgrasp_pool_workers_idle", "Workers free.", s.idle)
        yield GaugeMetricFamily(
            "dualgrasp_pool_workers_starting", "Workers starting (replacements).", s.starting
        )
        yield GaugeMetricFamily(
            "dualgrasp_pool_queue_depth", "Requests waiting for a worker.", s.waiting
        )
        yield GaugeMetricFamily(
            "dualgrasp_pool_queue_size", "Bound of the queue (DUALGRASP_QUEUE_SIZE).", s.queue_size
        )
        restarts = CounterMetricFamily(
            "dualgrasp_pool_restarts",
            "Workers replaced, by reason (died, timeout, hung: no ping answer, startup_failed).",
            labels=["reason"],
        )
        for reason in ("died", "timeout", "hung", "startup_failed"):
            restarts.add_metric([reason], s.restarts.get(reason, 0))
        yield restarts
        jobs = CounterMetricFamily(
            "dualgrasp_pool_jobs",
            "Jobs handed to a worker, by outcome (ok: answered, also with an input error; "
            "timeout; died; unsent: the pipe refused it and it went to another worker).",
            labels=["outcome"],
        )
        for outcome in ("ok", "timeout", "died", "unsent"):
            jobs.add_metric([outcome], s.jobs.get(outcome, 0))
        yield jobs


class _UploadCollector:
    """The upload budget's gauges (``DUALGRASP_MAX_INFLIGHT_BYTES``), read at scrape time."""

    def __init__(self, uploads: Callable[[], tuple[int, int]]) -> None:
        self._uploads = uploads

    def collect(self) -> Iterator[Metric]:
        held, limit = self._uploads()
        yield GaugeMetricFamily(
            "dualgrasp_upload_bytes_held",
            "Request-body bytes held (received, or waiting for their answer).",
            held,
        )
        yield GaugeMetricFamily(
            "dualgrasp_upload_bytes_limit", "DUALGRASP_MAX_INFLIGHT_BYTES.", limit
        )


class Metrics:
    """Counters and histograms of one app; :meth:`render` gives the text exposition."""

    def __init__(
        self,
        pool_stats: Callable[[], PoolStats | None],
        uploads: Callable[[], tuple[int, int]] | None = None,
    ) -> None:
        # ``*_created`` series double the output and carry wall-clock times; off (global).
        prometheus_client.disable_created_metrics()  # type: ignore[no-untyped-call]
        self.registry = CollectorRegistry(auto_describe=False)
        self.requests = Counter(
            "dualgrasp_http_requests",
            "HTTP requests by route, method and status.",
            ["route", "method", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "dualgrasp_http_request_duration_seconds",
            "Time from the request's arrival to the end of its response (s), by route.",
            ["route"],
            buckets=_LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.compute = Histogram(
            "dualgrasp_compute_duration_seconds",
            "Time a worker spent on one request: parse, plan, encode (s).",
            buckets=_LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.tested = Histogram(
            "dualgrasp_search_tested_points",
            "Candidate points the search tested per request.",
            buckets=_TESTED_BUCKETS,
            registry=self.registry,
        )
        self.grasps = Counter(
            "dualgrasp_grasps",
            "Planner answers by whether four contacts were found.",
            ["found"],
            registry=self.registry,
        )
        self.registry.register(_PoolCollector(pool_stats))
        if uploads is not None:
            self.registry.register(_UploadCollector(uploads))

    def observe_request(self, route: str, method: str, status: int, seconds: float) -> None:
        self.requests.labels(route, method, str(status)).inc()
        self.latency.labels(route).observe(seconds)

    def observe_compute(self, seconds: float, tested: int | None, found: bool | None) -> None:
        self.compute.observe(seconds)
        if tested is not None:
            self.tested.observe(tested)
        if found is not None:
            self.grasps.labels("true" if found else "false").inc()

    def render(self) -> bytes:
        return generate_latest(self.registry)
