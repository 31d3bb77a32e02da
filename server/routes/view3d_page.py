"""The viser 3D view through the API's own port, at ``/view3d/``.

viser serves its page and its websocket on a port of its own; a deployment behind one port
(a reverse proxy, an SSH tunnel, a container publishing 8000 only) cannot reach that. This
router relays both: ``GET /view3d/...`` fetches the file from viser's HTTP server, and the
websocket at ``/view3d`` (where viser's page connects: its own address without the
trailing slash) is piped both ways to viser's, with the subprotocol the page asked for.
"""

from __future__ import annotations

import asyncio
import contextlib
import urllib.error
import urllib.request

from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import RedirectResponse, Response
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from ..deps import View3DDep

router = APIRouter(include_in_schema=False)

PATH = "/view3d/"  # where the dashboard's iframe opens the 3D view


def _origin(view) -> str:
    """viser's own address as this server reaches it (loopback for a wildcard host)."""
    host = "127.0.0.1" if view.host in ("0.0.0.0", "::", "") else view.host
    return f"{host}:{view.port}"


@router.get("/view3d")
def view3d_slash():
    return RedirectResponse(PATH, status_code=307)


@router.api_route("/view3d/{path:path}", methods=["GET", "HEAD"])
async def view3d_file(path: str, request: Request, view: View3DDep):
    """A file of viser's page (its index for ``/view3d/``)."""
    if view is None:
        raise HTTPException(404, "the 3D view is not running on this server")
    status, body, kind = await asyncio.to_thread(_fetch, f"http://{_origin(view)}/{path}")
    return Response(body if request.method == "GET" else b"", status_code=status,
                    media_type=kind)


def _fetch(url: str) -> tuple[int, bytes, str | None]:
    """(status, body, content type) of one file of viser's HTTP server."""
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, r.read(), r.headers.get("content-type")
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read(), exc.headers.get("content-type")


@router.websocket("/view3d")
async def view3d_socket(ws: WebSocket):
    view = getattr(ws.app.state, "view3d", None)
    if view is None:
        await ws.close(code=1011, reason="the 3D view is not running on this server")
        return
    asked = [p.strip() for p in ws.headers.get("sec-websocket-protocol", "").split(",")
             if p.strip()]
    async with connect(f"ws://{_origin(view)}", subprotocols=asked or None,  # type: ignore[arg-type]
                       max_size=50 * 1024 * 1024, compression=None) as upstream:
        await ws.accept(subprotocol=upstream.subprotocol)
        tasks = [asyncio.create_task(_browser_to_viser(ws, upstream)),
                 asyncio.create_task(_viser_to_browser(upstream, ws))]
        _, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for t in pending:
            t.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
    with contextlib.suppress(Exception):
        await ws.close()


async def _browser_to_viser(ws: WebSocket, upstream) -> None:
    while True:
        msg = await ws.receive()
        if msg["type"] == "websocket.disconnect":
            return
        data = msg.get("bytes")
        await upstream.send(data if data is not None else msg.get("text", ""))


async def _viser_to_browser(upstream, ws: WebSocket) -> None:
    with contextlib.suppress(ConnectionClosed):
        async for data in upstream:
            if isinstance(data, bytes):
                await ws.send_bytes(data)
            else:
                await ws.send_text(data)
