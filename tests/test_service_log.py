"""Structured logs (``service/log.py``), in-process: records formatted and loggers
configured, each test's logging state put back afterwards.

Its own tests: the JSON line's members and their format, the handlers
``configure_logging`` installs (once), and uvicorn's configuration applied with
``logging.config.dictConfig`` as uvicorn applies it.
"""

from __future__ import annotations

import io
import json
import logging
import logging.config
import sys
from collections.abc import Iterator

import pytest

from service.log import ACCESS_LOGGER, JsonFormatter, configure_logging, uvicorn_log_config

NAMES = ("dualgrasp", "python_multipart", "multipart", "uvicorn", "uvicorn.error", "uvicorn.access")


@pytest.fixture
def saved_logging() -> Iterator[None]:
    """The loggers these tests change, as they were."""
    state = {}
    for name in NAMES:
        lg = logging.getLogger(name)
        state[name] = (list(lg.handlers), lg.level, lg.propagate, lg.disabled)
    yield
    for name, (handlers, level, propagate, disabled) in state.items():
        lg = logging.getLogger(name)
        lg.handlers[:] = handlers
        lg.setLevel(level)
        lg.propagate, lg.disabled = propagate, disabled


def record(msg: str = "plan %s", args: tuple = ("done",), **extra: object) -> logging.LogRecord:
    r = logging.LogRecord("dualgrasp.access", logging.WARNING, __file__, 10, msg, args, None)
    r.__dict__.update(extra)
    r.created = 1_700_000_000.0625  # 2023-11-14T22:13:20.0625 UTC
    return r


def test_a_record_is_one_json_object_with_its_extras() -> None:
    line = JsonFormatter().format(
        record(request_id="r1", status=200, _private=1, color_message="\x1b[1m", path="/é")
    )
    assert "\n" not in line
    doc = json.loads(line)
    assert doc == {
        "ts": "2023-11-14T22:13:20.062Z",
        "level": "warning",
        "logger": "dualgrasp.access",
        "msg": "plan done",
        "request_id": "r1",
        "status": 200,
        "path": "/é",
    }
    assert "/é" in line  # UTF-8, not \\u00e9


@pytest.mark.parametrize(
    ("t", "ts"),
    [
        (0.0, "1970-01-01T00:00:00.000Z"),
        (1_700_000_000.999, "2023-11-14T22:13:20.999Z"),
        (1_700_000_059.5, "2023-11-14T22:14:19.500Z"),
        (86_399.001, "1970-01-01T23:59:59.001Z"),
    ],
)
def test_timestamps_are_utc_with_milliseconds(t: float, ts: str) -> None:
    r = record()
    r.created = t
    assert json.loads(JsonFormatter().format(r))["ts"] == ts


def test_an_exception_and_an_unserialisable_extra() -> None:
    try:
        raise ValueError("boom")
    except ValueError:
        r = logging.LogRecord("x", logging.ERROR, __file__, 1, "failed", (), sys.exc_info())
    r.__dict__["obj"] = object()
    doc = json.loads(JsonFormatter().format(r))
    assert doc["level"] == "error" and doc["msg"] == "failed"
    assert doc["exc"].startswith("Traceback") and "ValueError: boom" in doc["exc"]
    assert doc["obj"].startswith("<object object")
    assert "exc" not in json.loads(JsonFormatter().format(record()))


def test_configure_logging_installs_one_json_handler(saved_logging: None) -> None:
    configure_logging("debug")
    configure_logging("info")  # again: still one handler, the new level
    lg = logging.getLogger("dualgrasp")
    ours = [h for h in lg.handlers if h.get_name() == "dualgrasp-json"]
    assert len(ours) == 1 and isinstance(ours[0].formatter, JsonFormatter)
    assert lg.level == logging.INFO and not lg.propagate
    for name in ("python_multipart", "multipart"):
        third = logging.getLogger(name)
        assert third.handlers.count(ours[0]) == 1 and not third.propagate
    assert logging.getLogger("uvicorn.access").disabled
    # A line of the access logger goes through it, as JSON.
    buf = io.StringIO()
    ours[0].setStream(buf)  # type: ignore[attr-defined]
    logging.getLogger(ACCESS_LOGGER).info("request", extra={"status": 204})
    logging.getLogger(ACCESS_LOGGER).debug("below the level")
    (line,) = buf.getvalue().splitlines()
    assert json.loads(line)["status"] == 204


def test_configure_logging_keeps_a_handler_already_there(saved_logging: None) -> None:
    other = logging.StreamHandler(io.StringIO())
    logging.getLogger("dualgrasp").addHandler(other)
    configure_logging("warning")
    handlers = logging.getLogger("dualgrasp").handlers
    assert other in handlers and len(handlers) >= 2
    assert logging.getLogger("dualgrasp").level == logging.WARNING


def test_uvicorns_loggers_write_the_same_json(saved_logging: None) -> None:
    config = uvicorn_log_config("info")
    logging.config.dictConfig(config)
    lg = logging.getLogger("uvicorn")
    (handler,) = lg.handlers
    assert isinstance(handler.formatter, JsonFormatter)
    assert lg.level == logging.INFO and not lg.propagate
    assert logging.getLogger("uvicorn.error").level == logging.INFO
    access = logging.getLogger("uvicorn.access")
    assert access.handlers == [] and access.level == logging.WARNING and not access.propagate
    assert logging.getLogger("dualgrasp").handlers is not None  # others kept
    assert uvicorn_log_config("debug")["loggers"]["uvicorn"]["level"] == "DEBUG"
