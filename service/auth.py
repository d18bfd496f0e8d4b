"""Optional bearer keys for ``/v1/*`` (``DUALGRASP_API_KEYS``); health and metrics stay open."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from .problems import ProblemError

__all__ = ["bearer_scheme", "require_api_key"]

bearer_scheme = HTTPBearer(
    auto_error=False,
    scheme_name="bearer",
    description="Required only when the service is started with DUALGRASP_API_KEYS set.",
)


def key_matches(candidate: str, keys: tuple[str, ...]) -> bool:
    """Constant-time membership: every key is compared, whatever matches first."""
    given = candidate.encode()
    found = False
    for key in keys:
        found |= hmac.compare_digest(given, key.encode())
    return found


async def require_api_key(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> None:
    """Dependency: 401 unless keys are off or the request carries one of them."""
    keys: tuple[str, ...] = request.app.state.settings.api_keys
    if not keys:
        return
    if credentials is None:
        raise ProblemError("unauthorized", "missing 'Authorization: Bearer <key>' header")
    if not key_matches(credentials.credentials, keys):
        raise ProblemError("unauthorized", "the bearer key is not valid")
