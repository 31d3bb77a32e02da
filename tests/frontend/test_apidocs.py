"""The API's documentation page in a real browser (Debian's chromium through playwright):
/docs (Swagger UI) renders every operation from files this server serves, and no request
leaves 127.0.0.1 (FastAPI's own page loads its script from a CDN)."""

import shutil

import pytest

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (apt-get install -y chromium): the "
    "documentation pages are checked in a real browser")

httpx = pytest.importorskip("httpx")
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is needed")

LOCAL = ("http://127.0.0.1:", "data:", "blob:http://127.0.0.1:")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from server.launch import LiveServer, ServerFailed

    s = LiveServer(tmp_path_factory.mktemp("data"), workers=1)
    try:
        s.start()
    except ServerFailed as exc:
        pytest.fail(str(exc))
    yield s
    s.close()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture
def page(browser):
    """A page whose every request and console error is recorded; requests off the
    machine are refused (so a page that depends on one fails here, as it would
    offline) and listed."""
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    pg = ctx.new_page()
    pg.urls, pg.errors = [], []
    pg.on("request", lambda r: pg.urls.append(r.url))
    pg.on("console", lambda m: pg.errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: pg.errors.append(f"uncaught: {e}"))
    ctx.route(lambda url: not url.startswith(LOCAL), lambda route: route.abort())
    yield pg
    ctx.close()


def _operations(server) -> list[dict]:
    doc = httpx.get(f"{server.url}/openapi.json", timeout=30).json()
    return [op for ops in doc["paths"].values() for op in ops.values()]


def test_swagger_ui_renders_every_operation_from_this_machine(server, page):
    ops = _operations(server)
    page.goto(f"{server.url}/docs")
    page.wait_for_selector(".opblock", timeout=30_000)
    page.wait_for_function(f"document.querySelectorAll('.opblock').length >= {len(ops)}",
                           timeout=30_000)
    text = page.inner_text("#swagger-ui")
    assert "ipwec" in text
    for op in ops:
        assert op["summary"] in text, op["operationId"]
    assert page.locator(".opblock").count() == len(ops)
    # the token's scheme: the Authorize button
    assert page.locator("button.authorize").count() == 1
    # an operation opens, its schema rendered
    page.click("#operations-jobs-submit_identify_job .opblock-summary")
    page.wait_for_selector("#operations-jobs-submit_identify_job .opblock-body",
                           timeout=10_000)
    away = [u for u in page.urls if not u.startswith(LOCAL)]
    assert not away, f"requests off the machine: {away}"
    assert f"{server.url}/vendor/docs/swagger-ui-bundle.js" in page.urls
    assert not page.errors, page.errors



def test_no_page_loads_anything_from_a_cdn(server):
    """FastAPI's ReDoc page is not served (its bundle loads a logo from its CDN)."""
    assert httpx.get(f"{server.url}/redoc", timeout=30).status_code == 404
