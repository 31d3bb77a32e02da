"""The 3D view through the API's own port: a deployment that publishes one port (a proxy,
a tunnel, a container) reaches viser's page and its websocket at /view3d/."""

import pytest
from fastapi.testclient import TestClient

from server.app import create_app

from server.launch import free_port

viser = pytest.importorskip("viser")


def test_the_page_and_the_socket_of_the_3d_view_on_the_api_port(tmp_path, make_settings):
    port = free_port()
    with TestClient(create_app(make_settings(tmp_path, view3d=True, view3d_port=port))) as c:
        info = c.get("/api/view3d").json()
        assert info["url"] == "/view3d/" and info["direct_url"].endswith(f":{info['port']}/")
        r = c.get("/view3d", follow_redirects=False)
        assert r.status_code == 307 and r.headers["location"] == "/view3d/"
        page = c.get("/view3d/")
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        assert b"<script" in page.content and len(page.content) > 10_000
        assert c.head("/view3d/").status_code == 200
        assert c.get("/view3d/no-such-file.js").status_code == 404
        # the page's websocket, relayed to viser's: the server's first messages come through
        with c.websocket_connect("/view3d", subprotocols=[f"viser-v{viser.__version__}"]) as ws:
            first = ws.receive_bytes()
            assert len(first) > 0


def test_without_a_3d_view_its_page_is_a_clear_404(tmp_path, make_settings):
    with TestClient(create_app(make_settings(tmp_path))) as c:
        r = c.get("/view3d/")
        assert r.status_code == 404 and "3D view" in r.json()["detail"]
