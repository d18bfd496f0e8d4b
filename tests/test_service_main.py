"""``python -m service`` (``service/__main__.py``): the server it configures from the
settings, the signals it takes over, and its exit status, with uvicorn's server replaced
by one that records its configuration (the live tests start the real one)."""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator
from typing import Any, ClassVar

import pytest
import uvicorn

import service.__main__ as entry
from service.protocol import MAX_HEADER_BYTES


class _Recorder:
    """Stands for ``uvicorn.Server``: keeps the config, and on ``run`` what the process
    would answer a signal with, then marks the app fatal when asked to."""

    configs: ClassVar[list[uvicorn.Config]] = []
    handlers: ClassVar[dict[int, Any]] = {}
    fatal = False

    def __init__(self, config: uvicorn.Config) -> None:
        self.config = config
        _Recorder.configs.append(config)

    def run(self) -> None:
        _Recorder.handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
        if _Recorder.fatal:
            app: Any = self.config.app
            app.state.fatal = True


@pytest.fixture
def recorded(monkeypatch: pytest.MonkeyPatch) -> Iterator[type[_Recorder]]:
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    _Recorder.configs, _Recorder.handlers, _Recorder.fatal = [], {}, False
    monkeypatch.setattr(uvicorn, "Server", _Recorder)
    for name, value in {
        "DUALGRASP_PORT": "8123",
        "DUALGRASP_HOST": "127.0.0.1",
        "DUALGRASP_GRACEFUL_TIMEOUT_S": "7.2",
        "DUALGRASP_HEADER_TIMEOUT_S": "4",
        "DUALGRASP_KEEPALIVE_TIMEOUT_S": "3.5",
        "DUALGRASP_WORKERS": "1",
    }.items():
        monkeypatch.setenv(name, value)
    yield _Recorder
    for s, handler in saved.items():
        signal.signal(s, handler)


def test_the_server_is_configured_from_the_settings(recorded: type[_Recorder]) -> None:
    assert entry.main() == 0
    (config,) = recorded.configs
    assert (config.host, config.port) == ("127.0.0.1", 8123)
    # One second beyond the app's own graceful stop, so that the app answers first.
    assert config.timeout_graceful_shutdown == math.ceil(7.2) + 1
    assert config.timeout_keep_alive == 3.5
    assert config.h11_max_incomplete_event_size == MAX_HEADER_BYTES
    assert config.access_log is False and config.server_header is False
    assert config.proxy_headers is False


def test_sigterm_and_sigint_are_taken_over_for_a_graceful_stop(
    recorded: type[_Recorder],
) -> None:
    entry.main()
    for s in (signal.SIGTERM, signal.SIGINT):
        handler = recorded.handlers[s]
        assert callable(handler) and handler not in (signal.SIG_DFL, signal.default_int_handler)
        assert handler(s, None) is None  # uvicorn's re-raise then returns: exit 0


def test_a_pool_that_gave_up_exits_3(recorded: type[_Recorder]) -> None:
    recorded.fatal = True
    assert entry.main() == 3


def test_a_bad_setting_exits_2_before_any_server(
    recorded: type[_Recorder], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("DUALGRASP_PORT", "eighty")
    assert entry.main() == 2
    assert recorded.configs == []
    assert "DUALGRASP_PORT" in capsys.readouterr().err
