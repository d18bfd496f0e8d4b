"""dualgrasp's HTTP service: FastAPI over the library, CPU work in a pool of processes.

``uvicorn service.app:app`` or ``python -m service``; configured by ``DUALGRASP_*``
environment variables (:class:`Settings`). Imports are lazy so that worker processes,
which import this package first, load numpy and OpenCV only after their environment
is set.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .app import create_app
    from .settings import Settings

__all__ = ["Settings", "create_app"]


def __getattr__(name: str) -> Any:
    if name == "create_app":
        from .app import create_app

        return create_app
    if name == "Settings":
        from .settings import Settings

        return Settings
    raise AttributeError(name)
