"""Structured logs: one JSON object per line, on standard error.

The access logger writes exactly one line per request (see
:class:`service.middleware.RequestContextMiddleware`); uvicorn's own access log is turned
off so it is not doubled.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from typing import Any

__all__ = ["ACCESS_LOGGER", "JsonFormatter", "configure_logging", "uvicorn_log_config"]

ACCESS_LOGGER = "dualgrasp.access"
_HANDLER_NAME = "dualgrasp-json"
#: Not copied into the JSON: the record's own attributes, and uvicorn's ``color_message``
#: (the message again, with ANSI colour escapes, for terminals).
_RESERVED = frozenset(logging.makeLogRecord({}).__dict__) | {"message", "asctime", "color_message"}


class JsonFormatter(logging.Formatter):
    """``{"ts", "level", "logger", "msg", ...extra}``; ``extra=`` members kept as given."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "ts": _utc(record.created),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
        }
        for key, value in record.__dict__.items():
            if key not in _RESERVED and not key.startswith("_"):
                out[key] = value
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str, ensure_ascii=False)


def _utc(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int(t % 1 * 1000):03d}Z"


def configure_logging(level: str) -> None:
    """Send ``dualgrasp.*`` logs as JSON lines to stderr (idempotent)."""
    logger = logging.getLogger("dualgrasp")
    logger.setLevel(level.upper())
    if not any(h.get_name() == _HANDLER_NAME for h in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.set_name(_HANDLER_NAME)
        handler.setFormatter(JsonFormatter())
        logger.addHandler(handler)
    logger.propagate = False
    # python-multipart logs its parse warnings ("Skipping data after last boundary") with
    # no handler of its own: Python's last-resort handler printed them as bare text.
    ours = next(h for h in logger.handlers if h.get_name() == _HANDLER_NAME)
    for name in ("python_multipart", "multipart"):
        third = logging.getLogger(name)
        if ours not in third.handlers:
            third.addHandler(ours)
        third.propagate = False
    # One access line per request is ours; uvicorn's would double it.
    logging.getLogger("uvicorn.access").disabled = True


def uvicorn_log_config(level: str) -> dict[str, Any]:
    """A ``logging.config.dictConfig`` for uvicorn's own loggers, in the same JSON format."""
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"json": {"()": f"{__name__}.JsonFormatter"}},
        "handlers": {
            "stderr": {
                "class": "logging.StreamHandler",
                "formatter": "json",
                "stream": "ext://sys.stderr",
            }
        },
        "loggers": {
            "uvicorn": {"handlers": ["stderr"], "level": level.upper(), "propagate": False},
            "uvicorn.error": {"level": level.upper()},
            "uvicorn.access": {"handlers": [], "level": "WARNING", "propagate": False},
        },
    }
