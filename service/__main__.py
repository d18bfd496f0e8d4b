"""``python -m service``: uvicorn with the ``DUALGRASP_*`` settings, exit 0 on SIGTERM.

Module level imports stay minimal: worker processes (``spawn``) re-import the main module.
"""

from __future__ import annotations


def main() -> int:
    """Serve until SIGTERM or SIGINT.

    Exit status: 0 after a graceful stop; 2 on a bad setting; 3 when the worker pool could
    not start or gave up restarting workers (so a supervisor restarts the service).
    """
    import math
    import signal
    import sys

    from .settings import Settings, SettingsError

    try:
        settings = Settings.from_env()
    except SettingsError as exc:
        print(f"dualgrasp: {exc}", file=sys.stderr)
        return 2

    import uvicorn

    from .app import create_app
    from .log import uvicorn_log_config
    from .protocol import MAX_HEADER_BYTES, protocol_class

    # uvicorn re-raises the signal it stopped on once it has shut down gracefully; with a
    # no-op handler installed that re-raise returns, and a graceful stop exits 0.
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, frame: None)
    # The app itself begins the shutdown at the signal (service.app._chain_server_signals).
    app = create_app(settings)

    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        log_config=uvicorn_log_config(settings.log_level),
        log_level=settings.log_level,
        access_log=False,
        # One second more than the app's own: at DUALGRASP_GRACEFUL_TIMEOUT_S the app
        # answers what still runs (503 shutting_down), before uvicorn would cut it.
        timeout_graceful_shutdown=math.ceil(settings.graceful_timeout_s) + 1,
        proxy_headers=False,
        server_header=False,
        # h11 with deadlines and problem documents of its own (service/protocol.py).
        http=protocol_class(settings.header_timeout_s),
        h11_max_incomplete_event_size=MAX_HEADER_BYTES,
        timeout_keep_alive=settings.keepalive_timeout_s,  # type: ignore[arg-type]  # a float works
    )
    uvicorn.Server(config).run()
    return 3 if app.state.fatal else 0


if __name__ == "__main__":
    raise SystemExit(main())
