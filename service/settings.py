"""Service settings, read once from ``DUALGRASP_*`` environment variables.

Every setting has a default; a value that does not parse is a start-up error naming the
variable (the service refuses to run half-configured rather than guess).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any, TypeVar

__all__ = ["PREFIX", "Settings", "SettingsError", "cfs_quota_cpus", "default_workers"]

PREFIX = "DUALGRASP_"
_LOG_LEVELS = ("critical", "error", "warning", "info", "debug")
_LOOPBACK = ("127.0.0.1", "::1", "localhost")
# A browser's Origin header: scheme://host[:port], or "*" for any.
_ORIGIN = re.compile(r"\*|https?://[^/\s:]+(:[0-9]{1,5})?")

T = TypeVar("T")


class SettingsError(ValueError):
    """An environment variable holds a value the service cannot use."""


def default_workers(cgroup_root: str = "/sys/fs/cgroup") -> int:
    """CPUs this process may use: its cpuset, capped by a CFS quota when one is set.

    The cpuset is ``docker --cpuset-cpus``; the quota is ``docker --cpus``, a Kubernetes CPU
    limit or a systemd ``CPUQuota`` (cgroup v2 ``cpu.max``, v1 ``cpu.cfs_quota_us`` over
    ``cpu.cfs_period_us``), rounded up: 1.5 CPUs -> 2 workers, which together still get
    all the quota (one would leave half of it unused).
    """
    try:
        cpus = max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        cpus = max(1, os.cpu_count() or 1)
    quota = cfs_quota_cpus(cgroup_root)
    if quota is not None:
        cpus = min(cpus, max(1, math.ceil(quota - 1e-9)))
    return cpus


def cfs_quota_cpus(cgroup_root: str = "/sys/fs/cgroup") -> float | None:
    """The CFS quota of this process's cgroup in CPUs (quota / period), or None if unlimited.

    Looked up in the process's own cgroup (``/proc/self/cgroup``) and, in a container with
    its own cgroup namespace or a v1 mount of its cgroup, at the hierarchy's root.
    """
    own = _own_cgroups()
    v2 = [os.path.join(cgroup_root, own.get("", "/").lstrip("/"), "cpu.max")]
    v2.append(os.path.join(cgroup_root, "cpu.max"))
    for path in v2:
        text = _read(path)
        if text is not None:
            parts = text.split()
            if len(parts) == 2 and parts[0] != "max":
                with contextlib.suppress(ValueError, ZeroDivisionError):
                    return int(parts[0]) / int(parts[1])
            return None
    for controller in ("cpu", "cpu,cpuacct", "cpuacct,cpu"):
        rel = own.get(controller, "/").lstrip("/")
        for base in (os.path.join(cgroup_root, controller, rel),
                     os.path.join(cgroup_root, controller)):  # fmt: skip
            quota, period = _read(base + "/cpu.cfs_quota_us"), _read(base + "/cpu.cfs_period_us")
            if quota is None or period is None:
                continue
            with contextlib.suppress(ValueError, ZeroDivisionError):
                q = int(quota)
                return q / int(period) if q > 0 else None
    return None


def _own_cgroups() -> dict[str, str]:
    """``{controllers: path}`` from ``/proc/self/cgroup`` (v2's unified line has key "")."""
    out: dict[str, str] = {}
    for line in (_read("/proc/self/cgroup") or "").splitlines():
        parts = line.split(":", 2)
        if len(parts) == 3:
            out[parts[1]] = parts[2]
    return out


def _read(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return None


@dataclass(frozen=True, slots=True)
class Settings:
    """Configuration of one service process.

    Attributes
    ----------
    host, port : str, int
        Where ``python -m service`` listens.
    workers : int
        Worker processes in the pool (default: one per CPU available to the process).
    queue_size : int
        Requests that may wait for a free worker; beyond that, 503 at once.
    timeout_s : float
        Time limit of one computation in a worker (s); past it, 504 and the worker is
        replaced.
    max_body_bytes : int
        Largest request body (bytes), enforced while it streams in.
    max_pixels : int
        Largest image (width x height, px), checked from the header before decoding.
    max_decoded_bytes : int
        Largest decoded image (bytes: width x height x channels x bytes per channel), read
        from the header before decoding: a small file of a huge 16-bit RGBA picture is
        refused (413) even under ``max_pixels``. The default is ``max_pixels`` pictures
        of 8-bit RGBA (160 MB).
    max_boundary_points : int
        Largest boundary given as JSON points.
    api_keys : tuple of str
        Accepted bearer keys for ``/v1/*``; empty: no authentication.
    log_level : str
        ``critical``, ``error``, ``warning``, ``info`` or ``debug``.
    graceful_timeout_s : float
        On SIGTERM, how long in-flight requests may take to finish before they are cut (s).
    startup_timeout_s : float
        How long a new worker process may take to import the library and report ready (s).
    calibration_dir : str
        Directory of named calibrations (``calibration=NAME`` reads ``NAME.json``; files
        are read again when they change); empty: none.
    max_inflight_bytes : int
        Request-body bytes the process may hold at once, received so far or waiting for
        their answer (bytes); a request whose next chunk would go past it is answered 503
        ``uploads_full`` (at once, before its body is read, when its declared length does
        not fit).
    cors_origins : tuple of str
        Browser origins (``https://hmi.example:8443``, or ``*`` for any) whose pages may
        call the API from another origin (CORS); empty: none, the operator page (same
        origin) and non-browser clients need none.
    body_timeout_s : float
        Time a client has to send a request body (s); past it, 408 ``body_timeout`` and
        the bytes it held are released. 0 (the default): automatic, 2 s per MiB of the
        body (its declared length, else ``max_body_bytes``) and at least 10 s.
    header_timeout_s : float
        Time a client has to send a request's headers once it has connected or its
        previous answer was sent (s); past it, the connection is closed (408
        ``header_timeout`` if part of a request had arrived). A slowloris client holds a
        connection no longer than this.
    keepalive_timeout_s : float
        An idle keep-alive connection is closed after this (s).
    drain_s : float
        On SIGTERM, how long the service still accepts connections (s), answering each new
        request 503 ``shutting_down`` while readiness already fails, so that a balancer
        which has not yet seen the change gets an answer instead of a reset.
    test_hold_dir : str
        Tests only, empty (off) by default: a directory through which a request with the
        header ``X-Dualgrasp-Test-Hold: <token>`` holds its worker until the test creates
        ``<dir>/<token>.release``. Refused unless ``host`` is a loopback address, so no
        deployment (the image listens on 0.0.0.0) can have it.
    """

    host: str = "0.0.0.0"
    port: int = 8000
    workers: int = 0
    queue_size: int = 64
    timeout_s: float = 5.0
    max_body_bytes: int = 20 * 1024 * 1024
    max_pixels: int = 40_000_000
    max_decoded_bytes: int = 160_000_000
    max_boundary_points: int = 100_000
    api_keys: tuple[str, ...] = ()
    log_level: str = "info"
    graceful_timeout_s: float = 8.0
    startup_timeout_s: float = 60.0
    calibration_dir: str = ""
    max_inflight_bytes: int = 256 * 1024 * 1024
    cors_origins: tuple[str, ...] = ()
    body_timeout_s: float = 0.0
    header_timeout_s: float = 10.0
    keepalive_timeout_s: float = 5.0
    drain_s: float = 1.0
    test_hold_dir: str = ""

    def __post_init__(self) -> None:
        if self.workers == 0:
            object.__setattr__(self, "workers", default_workers())
        checks: list[tuple[str, bool, str]] = [
            ("port", 0 <= self.port <= 65535, "an integer from 0 to 65535"),
            ("workers", 1 <= self.workers <= 256, "an integer from 1 to 256, or 0 for one per CPU"),
            ("queue_size", 0 <= self.queue_size <= 100_000, "an integer from 0 to 100000"),
            ("timeout_s", _positive(self.timeout_s), "a number of seconds > 0"),
            ("max_body_bytes", self.max_body_bytes >= 1, "an integer >= 1"),
            ("max_pixels", self.max_pixels >= 1, "an integer >= 1"),
            ("max_decoded_bytes", self.max_decoded_bytes >= 1, "an integer >= 1"),
            ("max_boundary_points", self.max_boundary_points >= 8, "an integer >= 8"),
            ("log_level", self.log_level in _LOG_LEVELS, "one of " + ", ".join(_LOG_LEVELS)),
            ("graceful_timeout_s", _positive(self.graceful_timeout_s), "a number of seconds > 0"),
            ("startup_timeout_s", _positive(self.startup_timeout_s), "a number of seconds > 0"),
            (
                "max_inflight_bytes",
                self.max_inflight_bytes >= self.max_body_bytes,
                f"an integer >= DUALGRASP_MAX_BODY_BYTES ({self.max_body_bytes})",
            ),
            (
                "body_timeout_s",
                math.isfinite(self.body_timeout_s) and self.body_timeout_s >= 0,
                "a number of seconds >= 0 (0: 2 s per MiB, at least 10 s)",
            ),
            ("header_timeout_s", _positive(self.header_timeout_s), "a number of seconds > 0"),
            (
                "keepalive_timeout_s",
                _positive(self.keepalive_timeout_s),
                "a number of seconds > 0",
            ),
            (
                "drain_s",
                math.isfinite(self.drain_s) and 0 <= self.drain_s <= 60,
                "a number of seconds from 0 to 60",
            ),
            (
                "test_hold_dir",
                not self.test_hold_dir or self.host in _LOOPBACK,
                "empty: a test-only hook, refused unless DUALGRASP_HOST is a loopback address",
            ),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise SettingsError(
                    f"{env_name(name)}={getattr(self, name)!r}: expected {expected}"
                )
        if any(not key or key != key.strip() for key in self.api_keys):
            raise SettingsError(f"{env_name('api_keys')}: keys must be non-empty, no spaces")
        origins = self.cors_origins
        if not all(_ORIGIN.fullmatch(o) for o in origins) or ("*" in origins and len(origins) > 1):
            raise SettingsError(
                f"{env_name('cors_origins')}={','.join(origins)!r}: expected '*' alone, or "
                "comma-separated origins such as https://hmi.example:8443 (scheme, host and "
                "port; no path, no trailing slash)"
            )

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Settings:
        """Read every setting from ``DUALGRASP_<NAME>``; unset or empty means the default."""
        env = os.environ if environ is None else environ
        parsers: dict[str, Callable[[str], Any]] = {
            "host": str,
            "port": int,
            "workers": int,
            "queue_size": int,
            "timeout_s": float,
            "max_body_bytes": int,
            "max_pixels": int,
            "max_decoded_bytes": int,
            "max_boundary_points": int,
            "api_keys": _parse_keys,
            "log_level": lambda v: v.strip().lower(),
            "graceful_timeout_s": float,
            "startup_timeout_s": float,
            "calibration_dir": str,
            "max_inflight_bytes": int,
            "cors_origins": _parse_keys,
            "body_timeout_s": float,
            "header_timeout_s": float,
            "keepalive_timeout_s": float,
            "drain_s": float,
            "test_hold_dir": str,
        }
        values: dict[str, Any] = {}
        for f in fields(cls):
            raw = env.get(env_name(f.name), "")
            if raw.strip() == "":
                continue
            try:
                values[f.name] = parsers[f.name](raw.strip())
            except ValueError:
                raise SettingsError(f"{env_name(f.name)}={raw!r} does not parse") from None
        return cls(**values)

    def as_env(self) -> dict[str, str]:
        """The settings as environment variables (round-trips through :meth:`from_env`)."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[env_name(f.name)] = ",".join(value) if isinstance(value, tuple) else str(value)
        return out


def env_name(field_name: str) -> str:
    """Environment variable of a setting: ``timeout_s`` -> ``DUALGRASP_TIMEOUT_S``."""
    return PREFIX + field_name.upper()


def _parse_keys(raw: str) -> tuple[str, ...]:
    return tuple(key.strip() for key in raw.split(",") if key.strip())


def _positive(x: float) -> bool:
    return math.isfinite(x) and x > 0
