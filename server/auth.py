"""The API token: with ``IPWEC_API_TOKEN`` set, every ``/api`` call must carry it.

The check is an ASGI middleware in front of the routes rather than a route dependency,
so that it answers before anything else happens: before an upload's body is read (no
unauthenticated 100 MB spooled to disk), before a body is parsed (a malformed body from a
stranger is a 401, not a 422), and for every path under ``/api``, also those no route
serves. ``/api.js`` is a module of the page, not an API call, and stays open. The token
comes as ``Authorization: Bearer <token>``, ``X-API-Token: <token>`` or, for the event
streams (``EventSource`` sends no headers), ``?token=<token>``.
"""

from __future__ import annotations

import hmac

from starlette.requests import Request
from starlette.responses import JSONResponse

__all__ = ["TokenGuard", "is_api_path", "given_token"]

UNAUTHORISED = ("Authorization: missing or wrong API token; send "
                "'Authorization: Bearer <IPWEC_API_TOKEN>'")


def is_api_path(path: str) -> bool:
    """``/api`` and everything under ``/api/`` (not ``/api.js``)."""
    return path == "/api" or path.startswith("/api/")


def given_token(request: Request) -> str:
    """The token a request carries, or "" when it carries none."""
    auth = request.headers.get("authorization", "")
    return (auth[7:] if auth.lower().startswith("bearer ") else
            request.headers.get("x-api-token") or request.query_params.get("token") or "")


class TokenGuard:
    """ASGI middleware answering 401 to an ``/api`` request without ``token``."""

    def __init__(self, app, token: str):
        self.app = app
        self.token = token.encode()

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http":
            request = Request(scope)
            if is_api_path(request.url.path) and not hmac.compare_digest(
                    given_token(request).encode(), self.token):
                response = JSONResponse(status_code=401, content={"detail": UNAUTHORISED},
                                        headers={"WWW-Authenticate": "Bearer"})
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)
