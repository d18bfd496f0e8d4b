"""``DUALGRASP_*`` settings: defaults, parsing, refusal of bad values."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from service.settings import (
    Settings,
    SettingsError,
    cfs_quota_cpus,
    default_workers,
    env_name,
)
from tests.service_support import ROOT


def test_defaults() -> None:
    s = Settings.from_env({})
    assert s.port == 8000
    assert s.workers == default_workers() >= 1
    assert s.max_body_bytes == 20 * 1024 * 1024
    assert s.max_pixels == 40_000_000
    assert s.api_keys == ()


def test_every_setting_is_read_from_its_variable() -> None:
    env = {
        "DUALGRASP_HOST": "127.0.0.1",
        "DUALGRASP_PORT": "9001",
        "DUALGRASP_WORKERS": "3",
        "DUALGRASP_QUEUE_SIZE": "7",
        "DUALGRASP_TIMEOUT_S": "2.5",
        "DUALGRASP_MAX_BODY_BYTES": "1000",
        "DUALGRASP_MAX_PIXELS": "250000",
        "DUALGRASP_MAX_DECODED_BYTES": "1000000",
        "DUALGRASP_MAX_BOUNDARY_POINTS": "900",
        "DUALGRASP_API_KEYS": " a1, b2 ,,",
        "DUALGRASP_LOG_LEVEL": "WARNING",
        "DUALGRASP_GRACEFUL_TIMEOUT_S": "3",
        "DUALGRASP_STARTUP_TIMEOUT_S": "9",
        "DUALGRASP_CALIBRATION_DIR": "/etc/dualgrasp/calibrations",
        "DUALGRASP_MAX_INFLIGHT_BYTES": "5000",
        "DUALGRASP_CORS_ORIGINS": "https://hmi.example:8443, http://10.0.0.7",
        "DUALGRASP_BODY_TIMEOUT_S": "4",
        "DUALGRASP_HEADER_TIMEOUT_S": "2",
        "DUALGRASP_KEEPALIVE_TIMEOUT_S": "1.5",
        "DUALGRASP_DRAIN_S": "0",
        "DUALGRASP_TEST_HOLD_DIR": "/tmp/holds",
    }
    assert {env_name(f.name) for f in dataclasses.fields(Settings)} == set(env)
    s = Settings.from_env(env)
    assert (s.host, s.port, s.workers, s.queue_size, s.timeout_s) == ("127.0.0.1", 9001, 3, 7, 2.5)
    assert (s.max_body_bytes, s.max_pixels, s.max_boundary_points) == (1000, 250000, 900)
    assert s.api_keys == ("a1", "b2")
    assert s.log_level == "warning"
    assert str(s.calibration_dir) == "/etc/dualgrasp/calibrations"
    assert (s.max_inflight_bytes, s.test_hold_dir) == (5000, "/tmp/holds")
    assert s.cors_origins == ("https://hmi.example:8443", "http://10.0.0.7")
    assert (s.body_timeout_s, s.header_timeout_s, s.keepalive_timeout_s) == (4, 2, 1.5)
    assert s.drain_s == 0 and s.max_decoded_bytes == 1_000_000
    assert Settings.from_env(s.as_env()) == s


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("PORT", "http"),
        ("PORT", "70000"),
        ("WORKERS", "-1"),
        ("QUEUE_SIZE", "-5"),
        ("TIMEOUT_S", "0"),
        ("TIMEOUT_S", "nan"),
        ("TIMEOUT_S", "inf"),
        ("MAX_BODY_BYTES", "0"),
        ("MAX_PIXELS", "1e6"),
        ("MAX_BOUNDARY_POINTS", "3"),
        ("LOG_LEVEL", "loud"),
        ("BODY_TIMEOUT_S", "-1"),
        ("BODY_TIMEOUT_S", "inf"),
        ("HEADER_TIMEOUT_S", "0"),
        ("KEEPALIVE_TIMEOUT_S", "nan"),
        ("DRAIN_S", "61"),
        ("CORS_ORIGINS", "https://hmi.example/"),
        ("CORS_ORIGINS", "hmi.example"),
        ("CORS_ORIGINS", "*,https://hmi.example"),
        ("GRACEFUL_TIMEOUT_S", "-1"),
        ("MAX_INFLIGHT_BYTES", "1000"),  # below the body limit: no body could ever pass
        ("TEST_HOLD_DIR", "/tmp"),  # the default host is 0.0.0.0: not a test server
    ],
)
def test_bad_values_are_refused_by_name(name: str, value: str) -> None:
    with pytest.raises(SettingsError, match=f"DUALGRASP_{name}"):
        Settings.from_env({f"DUALGRASP_{name}": value})


def test_empty_means_default() -> None:
    assert Settings.from_env({"DUALGRASP_PORT": "", "DUALGRASP_API_KEYS": " "}) == Settings()


def test_python_m_service_exits_2_on_a_bad_setting() -> None:
    env = {**os.environ, "DUALGRASP_TIMEOUT_S": "soon"}
    proc = subprocess.run(
        [sys.executable, "-m", "service"], cwd=ROOT, env=env, capture_output=True, timeout=30
    )
    assert proc.returncode == 2
    assert b"DUALGRASP_TIMEOUT_S" in proc.stderr


def _fake_cgroup(root: Path, files: dict[str, str]) -> str:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text + "\n")
    return str(root)


@pytest.mark.parametrize(
    ("files", "quota"),
    [
        ({"cpu.max": "100000 100000"}, 1.0),  # v2, docker --cpus 1
        ({"cpu.max": "150000 100000"}, 1.5),
        ({"cpu.max": "max 100000"}, None),  # v2, no limit
        ({"cpu/cpu.cfs_quota_us": "50000", "cpu/cpu.cfs_period_us": "100000"}, 0.5),  # v1
        ({"cpu,cpuacct/cpu.cfs_quota_us": "2000", "cpu,cpuacct/cpu.cfs_period_us": "1000"}, 2.0),
        ({"cpu/cpu.cfs_quota_us": "-1", "cpu/cpu.cfs_period_us": "100000"}, None),  # v1, none
        ({}, None),  # no cgroup file system at all
        ({"cpu.max": "150000"}, None),  # one field: not the v2 format, no quota, no crash
        # Not values the kernel accepts (1 ms a period at least), but never zero workers:
        ({"cpu.max": "0 100000"}, 0.0),  # a zero v2 quota: one worker, not none
        ({"cpu/cpu.cfs_quota_us": "0", "cpu/cpu.cfs_period_us": "100000"}, None),  # v1 0: none
        ({"cpu/cpu.cfs_quota_us": "50000"}, None),  # half a v1 pair: no quota, no crash
        ({"cpu/cpu.cfs_period_us": "100000"}, None),
    ],
    ids=[
        "v2-1",
        "v2-1.5",
        "v2-max",
        "v1-0.5",
        "v1-cpu,cpuacct-2",
        "v1-unlimited",
        "none",
        "v2-one-field",
        "v2-zero",
        "v1-zero",
        "v1-quota-only",
        "v1-period-only",
    ],
)
def test_cfs_quota_is_read_from_cgroup_v2_and_v1(
    tmp_path: Path, files: dict[str, str], quota: float | None
) -> None:
    root = _fake_cgroup(tmp_path, files)
    assert cfs_quota_cpus(root) == quota
    cpus = len(os.sched_getaffinity(0))
    expected = cpus if quota is None else min(cpus, max(1, math.ceil(quota)))
    assert default_workers(root) == expected


def test_workers_follow_a_quota_below_the_cpuset(tmp_path: Path) -> None:
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs 2 CPUs to tell a quota from the cpuset")
    assert default_workers(_fake_cgroup(tmp_path, {"cpu.max": "100000 100000"})) == 1


def test_defaults_of_the_decoded_image_limit() -> None:
    # 40 Mpx of 8-bit RGBA: the documented default of DUALGRASP_MAX_DECODED_BYTES.
    assert Settings.from_env({}).max_decoded_bytes == 160_000_000


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("PORT", "0"),  # let the system choose a port
        ("PORT", "65535"),
        ("WORKERS", "1"),
        ("WORKERS", "256"),
        ("QUEUE_SIZE", "0"),  # no waiting: 503 at once when every worker is busy
        ("QUEUE_SIZE", "100000"),
        ("MAX_BOUNDARY_POINTS", "8"),
        ("BODY_TIMEOUT_S", "0"),  # automatic
        ("DRAIN_S", "0"),
        ("DRAIN_S", "60"),
    ],
)
def test_the_ends_of_every_documented_range_are_accepted(name: str, value: str) -> None:
    s = Settings.from_env({f"DUALGRASP_{name}": value})
    assert getattr(s, name.lower()) == type(getattr(s, name.lower()))(value)


def test_one_cpu_in_the_cpuset_means_one_worker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # docker --cpuset-cpus 0: one worker, not two.
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    assert default_workers(str(tmp_path)) == 1


@pytest.mark.parametrize(("count", "workers"), [(None, 1), (1, 1), (3, 3)])
def test_without_a_cpuset_the_cpu_count_is_used(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, count: int | None, workers: int
) -> None:
    # A system without sched_getaffinity (not Linux): os.cpu_count(), None meaning unknown.
    monkeypatch.delattr(os, "sched_getaffinity")
    monkeypatch.setattr(os, "cpu_count", lambda: count)
    assert default_workers(str(tmp_path)) == workers


def _with_own_cgroup(monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    """This process's /proc/self/cgroup reads ``text`` (a container's, say)."""
    import service.settings as settings_module

    read = settings_module._read
    monkeypatch.setattr(
        settings_module, "_read", lambda path: text if path == "/proc/self/cgroup" else read(path)
    )


@pytest.mark.parametrize(
    ("own", "files", "quota"),
    [
        # v2: the process's own cgroup's cpu.max, not the root's.
        ("0::/system.slice/dualgrasp.service",
         {"system.slice/dualgrasp.service/cpu.max": "200000 100000", "cpu.max": "max 100000"},
         2.0),
        # v1: the quota of the process's own cpu cgroup, under its controller's mount.
        ("12:cpu,cpuacct:/docker/abc\n11:memory:/docker/abc",
         {"cpu,cpuacct/docker/abc/cpu.cfs_quota_us": "50000",
          "cpu,cpuacct/docker/abc/cpu.cfs_period_us": "100000"},
         0.5),
        # v1 in a container whose cgroup is mounted at the hierarchy's root: the path in
        # /proc/self/cgroup does not exist under the mount, the controller's root holds it.
        ("12:cpu,cpuacct:/docker/abc",
         {"cpu,cpuacct/cpu.cfs_quota_us": "300000", "cpu,cpuacct/cpu.cfs_period_us": "100000"},
         3.0),
    ],
    ids=["v2-own", "v1-own", "v1-mounted-at-root"],
)  # fmt: skip
def test_cfs_quota_is_looked_up_in_the_process_own_cgroup(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, own: str, files: dict[str, str], quota: float
) -> None:
    _with_own_cgroup(monkeypatch, own)
    assert cfs_quota_cpus(_fake_cgroup(tmp_path, files)) == quota


def test_every_default_is_the_one_docs_api_md_publishes() -> None:
    # An operator reads the defaults from docs/api.md's Settings table: they are the ones
    # the service runs with.
    section = (ROOT / "docs" / "api.md").read_text().split("\n## Settings\n", 1)[1]
    rows = [line for line in section.split("\n## ", 1)[0].splitlines() if line.startswith("|")]
    documented = {}
    for row in rows[2:]:
        name, default = (c.strip() for c in row.strip("|").split("|")[:2])
        documented[name.strip("`")] = default
    for f in dataclasses.fields(Settings):
        cell = documented[env_name(f.name)]
        if cell.startswith("empty"):
            assert f.default in ("", ()), f.name
        else:
            published = cell.split("`")[1]
            assert f.default == type(f.default)(published), (f.name, published)


def test_the_inflight_bound_may_equal_the_body_limit() -> None:
    # DUALGRASP_MAX_INFLIGHT_BYTES "at least DUALGRASP_MAX_BODY_BYTES": equal is allowed
    # (one body at a time), one byte less is refused.
    env = {"DUALGRASP_MAX_BODY_BYTES": "5000", "DUALGRASP_MAX_INFLIGHT_BYTES": "5000"}
    assert Settings.from_env(env).max_inflight_bytes == 5000
    with pytest.raises(SettingsError, match="DUALGRASP_MAX_INFLIGHT_BYTES"):
        Settings.from_env({**env, "DUALGRASP_MAX_INFLIGHT_BYTES": "4999"})
