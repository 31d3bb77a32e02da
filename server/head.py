"""HEAD wherever GET is: an ASGI middleware in front of the app.

FastAPI's routes answer only the methods they name, so a HEAD to a GET route would be a
405; Starlette's own routes and the static files answer HEAD already. Rather than a twin
of every GET route, :class:`HeadAsGet` passes every HEAD on as a GET and sends its answer
without the body (the HTTP server would drop it anyway).
"""

from __future__ import annotations

__all__ = ["HeadAsGet", "HEAD_KEY"]

#: the scope key :class:`HeadAsGet` sets on a HEAD request it passes on as a GET
HEAD_KEY = "ipwec.head"


class HeadAsGet:
    """ASGI middleware: HEAD wherever GET is. A HEAD request goes on as a GET (with
    ``scope[HEAD_KEY]`` set) and its answer's status and headers are sent without the
    body; a route whose body is a stream (the job events) looks at the key and answers
    with the headers alone. A path without GET still answers HEAD with 405."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "HEAD":
            await self.app(scope, receive, send)
            return
        ended = False

        async def headers_only(message):
            nonlocal ended
            if message["type"] == "http.response.start":
                await send(message)
            elif message["type"] == "http.response.body" and not ended:
                ended = True
                await send({"type": "http.response.body", "body": b"", "more_body": False})

        await self.app({**scope, "method": "GET", HEAD_KEY: True}, receive, headers_only)

