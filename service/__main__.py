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

    # uvicorn re-raises the signal it stopped on once it has shut down gracefully; with a
    # no-op handler installed that re-raise returns, and a graceful stop exits 0.
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, frame: None)
    app = create_app(settings)
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_config=uvicorn_log_config(settings.log_level),
        log_level=settings.log_level,
        access_log=False,
        timeout_graceful_shutdown=math.ceil(settings.graceful_timeout_s),
        proxy_headers=False,
        server_header=False,
    )
    return 3 if app.state.fatal else 0


if __name__ == "__main__":
    raise SystemExit(main())
