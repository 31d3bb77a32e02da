"""The dashboard in a real browser (Debian's chromium through playwright) on a real server.

A module-wide `ipwec serve` runs on a temporary data dir; every test opens the page afresh,
works through it like a user and checks what is drawn (plotly divs carry `.data`). Every
page is watched: no console error and no request to anything but 127.0.0.1. Screenshots
of a few panels go to docs/dashboard-*.png.
"""

import contextlib
import io
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.bench_files import savemat_bytes

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (apt-get install -y chromium): the "
    "dashboard tests drive a real browser")

httpx = pytest.importorskip("httpx")
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is needed")

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
LOCAL = ("http://127.0.0.1:", "ws://127.0.0.1:", "data:", "blob:http://127.0.0.1:")


@contextlib.contextmanager
def _serve(data, **env_extra):
    """`ipwec serve` on a data dir, as a user starts it (3D view on); yields its base URL."""
    from server.launch import LiveServer, ServerFailed, free_port

    env = {"IPWEC_VIEW3D": "1", "IPWEC_VIEW3D_PORT": str(free_port()), **env_extra}
    server = LiveServer(data, workers=2, env=env, ready_s=90.0)
    try:
        server.start()
    except ServerFailed as exc:
        pytest.fail(str(exc))
    try:
        page = httpx.get(server.url + "/", timeout=10)
        if page.status_code != 200 or "ipwec" not in page.text:
            pytest.fail(f"the server does not serve the dashboard at / ({page.status_code})")
        yield server.url
    finally:
        server.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with _serve(tmp_path_factory.mktemp("data")) as base:
        yield base


@pytest.fixture(scope="module")
def csvs(tmp_path_factory):
    import model
    from model.data.bench import bench_trials
    from model.data.trials import write_trial

    d = tmp_path_factory.mktemp("trials")
    trials = bench_trials("pendulum", model.default_params("pendulum"), seed=3, duration=40.0)
    return {k: write_trial(d / f"{k}.csv", tr) for k, tr in trials.items()}


@pytest.fixture(scope="module")
def stored(server, csvs):
    """train_1, train_2 and validation stored through the API: name -> id."""
    ids = {}
    for name in ("train_1", "train_2", "validation"):
        r = httpx.post(f"{server}/api/trials", data={"config": "pendulum", "name": name},
                       files={"file": (f"{name}.csv", io.BytesIO(csvs[name].read_bytes()),
                                       "text/csv")}, timeout=60)
        assert r.status_code == 201, r.text
        ids[name] = r.json()["id"]
    return ids


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        yield b
        b.close()


class Watched:
    """A page with its console errors and every URL it asked for."""

    def __init__(self, page):
        self.page = page
        self.errors, self.urls, self.allowed = [], [], []
        page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: self.errors.append(f"uncaught: {e}"))
        page.on("request", lambda r: self.urls.append(r.url))
        page.on("websocket", lambda w: self.urls.append(w.url))

    def open(self, base, tab="trials"):
        self.page.goto(f"{base}/#{tab}")
        self.page.wait_for_selector("body[data-ready=true]", timeout=30_000)
        return self.page

    def refusals_expected(self, status: int):
        """The test provokes a refusal: the browser's own log line about it is no error."""
        self.allowed.append(f"the server responded with a status of {status} ")

    def check(self):
        errors = [e for e in self.errors if not any(a in e for a in self.allowed)]
        assert not errors, f"console errors: {errors}"
        away = [u for u in self.urls if not u.startswith(LOCAL)]
        assert not away, f"requests off the machine: {away}"


@pytest.fixture
def watched(browser):
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    w = Watched(ctx.new_page())
    yield w
    ctx.close()
    w.check()


def _plot_data(page, div_id):
    return page.evaluate("""id => (document.getElementById(id).data || []).map(t => ({
        name: t.name, type: t.type, n: (t.x || []).length,
        rows: Array.isArray(t.z) ? t.z.length : 0}))""", div_id)


def _wait_job(page, prefix, timeout_s=1200):
    """Wait for a job of the panel to end (the bound only keeps a broken server from
    hanging the run: the server's job workers run at a lower priority than anything
    else on the machine, so a busy machine can hold a job back for minutes)."""
    sel = f"#{prefix}-progress[data-status=succeeded], #{prefix}-progress[data-status=failed]"
    page.wait_for_selector(sel, timeout=timeout_s * 1000)
    status = page.get_attribute(f"#{prefix}-progress", "data-status")
    assert status == "succeeded", page.inner_text(f"#panel-{_TAB[prefix]}")


_TAB = {"id": "identify", "sw": "sweeps", "gap": "gap", "pw": "modes"}


def _shot(page, name, selector="main"):
    DOCS.mkdir(exist_ok=True)
    page.locator(selector).screenshot(path=str(DOCS / f"dashboard-{name}.png"))


def test_page_loads_clean_and_local(server, watched):
    page = watched.open(server)
    assert page.evaluate("typeof Plotly") == "object"
    assert page.get_attribute("#tab-trials", "aria-selected") == "true"
    for tab in ("simulate", "identify", "sweeps", "gap", "modes", "view3d", "trials"):
        page.click(f"#tab-{tab}")
        assert page.is_visible(f"#panel-{tab}")
    page.click("#tab-modes")  # modes and Bode plots come without any job
    page.wait_for_selector("#bode-plot[data-drawn=true]", timeout=30_000)
    assert page.locator("#modes-table tbody tr").count() == 2
    assert any(t["n"] == 300 for t in _plot_data(page, "bode-plot"))
    page.wait_for_timeout(500)


def test_upload_trial_by_file_input_and_drop(server, csvs, watched, tmp_path):
    page = watched.open(server, "trials")
    # drag and drop puts the file in the form (a synthetic drop of a small file)
    page.evaluate("""() => {
        const dt = new DataTransfer();
        dt.items.add(new File(["t,theta_rel\\n0,0\\n"], "dropped.csv", {type: "text/csv"}));
        document.getElementById("trial-drop").dispatchEvent(
            new DragEvent("drop", {dataTransfer: dt, bubbles: true, cancelable: true}));
    }""")
    page.wait_for_function(
        "document.getElementById('trial-file-name').textContent.includes('dropped.csv')")
    # a MATLAB file (written by scipy) is named for what it is, not read as a CSV header
    mat = tmp_path / "struct.mat"
    mat.write_bytes(savemat_bytes({"data": {"t": np.arange(5) * 1e-3, "theta_rel": np.zeros(5)}}))
    page.set_input_files("#trial-file", str(mat))
    page.wait_for_function(
        "document.getElementById('trial-sniffed').textContent.startsWith('MATLAB file')")
    # the file picker: a wrong configuration is refused in words next to the button
    watched.refusals_expected(422)
    page.set_input_files("#trial-file", str(csvs["train_3"]))
    page.wait_for_function("document.getElementById('trial-config').value === 'pendulum'")
    page.select_option("#trial-config", "swing")
    page.click("#trial-upload")
    banner = page.wait_for_selector("#panel-trials [data-testid=error-banner]")
    assert "pendulum" in banner.inner_text()
    # a file with a header that needs the mapping editor and a gap in its time column:
    # stored, resampled, with the server's warning shown after upload and in the list
    lines = csvs["train_3"].read_text().splitlines()
    h = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    lines[h] = lines[h].replace("theta_rel", "enc2")
    del lines[h + 1000:h + 1005]
    odd = tmp_path / "odd_header.csv"
    odd.write_text("\n".join(lines) + "\n")
    page.set_input_files("#trial-file", str(odd))
    page.select_option("#trial-config", "pendulum")
    page.fill("#trial-name", "uploaded by the page")
    page.click("#trial-mapping summary")
    page.click("#trial-mapping-add")
    row = page.locator("#trial-mapping-rows tr").last
    row.locator(".map-role").select_option("theta_rel")
    row.locator(".map-column").fill("enc2")
    row.locator(".map-unit").select_option("rad")
    page.click("#trial-upload")
    page.wait_for_selector("[data-testid=upload-result]", timeout=60_000)
    assert "irregular sampling" in page.inner_text("[data-testid=upload-warnings]")
    assert page.locator("#panel-trials [data-testid=error-banner]").count() == 0
    row = page.locator("#trials-table tr", has_text="uploaded by the page")
    row.wait_for()
    assert "irregular sampling" in row.locator("[data-testid=trial-warnings]").inner_text()
    assert "40000" in row.inner_text() and "pendulum" in row.inner_text()
    page.wait_for_function("document.getElementById('trial-preview-plot').data?.length === 3")
    assert all(t["n"] > 1000 for t in _plot_data(page, "trial-preview-plot"))
    _shot(page, "trials")


def test_simulate_overlays_and_scores(server, stored, watched):
    page = watched.open(server, "simulate")
    page.select_option("#sim-config", "pendulum")
    page.wait_for_selector(f"#sim-trial option[value='{stored['validation']}']", state="attached")
    page.check("#sim-source-trial")
    page.select_option("#sim-trial", stored["validation"])
    page.select_option("#sim-variant", "both")
    page.click("#sim-run")
    page.wait_for_selector("#sim-plot[data-drawn=true]", timeout=60_000)
    traces = _plot_data(page, "sim-plot")
    assert {t["name"] for t in traces} == {"measured", "nonlinear", "linear"}
    assert len(traces) == 6 and all(t["n"] > 1000 for t in traces)  # 2 channels x 3
    rows = page.locator("#sim-scores-table tbody tr")
    assert rows.count() == 2 and "pendulum angle" in rows.first.inner_text()
    assert page.is_enabled("#sim-show3d")
    # an edited parameter goes along; a value out of bounds is refused in words
    watched.refusals_expected(422)
    page.click("#sim-params-box summary")
    page.fill("#sim-params input[data-name=J_2]", "50")
    page.click("#sim-run")
    banner = page.wait_for_selector("#panel-simulate [data-testid=error-banner]",
                                    timeout=30_000)
    assert "J_2" in banner.inner_text()
    _shot(page, "simulate")


def test_identify_to_completion_and_restore(server, stored, watched):
    page = watched.open(server, "identify")
    page.select_option("#id-config", "pendulum")
    page.wait_for_selector("#id-free-list input[value=J_2]")
    for name in ("train_1", "train_2"):
        page.check(f"#id-train input[value='{stored[name]}']")
    page.check(f"#id-validate input[value='{stored['validation']}']")
    page.locator("#id-free").get_by_text("none", exact=True).click()
    page.check("#id-free-list input[value=J_2]")
    page.check("#id-free-list input[value=b_rel]")
    page.click("#id-start")
    page.wait_for_selector("#id-progress[data-status]")
    _wait_job(page, "id")
    table = page.wait_for_selector("[data-testid=identify-param-table]")
    text = table.inner_text()
    assert "J_2" in text and "b_rel" in text and "deviation" in text
    assert page.locator("#id-param-table tr[data-param=J_2] td").nth(9).inner_text() != "held"
    assert page.locator("#id-fit-train tbody tr").count() == 4  # 2 trials x 2 channels
    assert page.locator("#id-fit-validation tbody tr").count() == 2
    page.wait_for_selector("#id-overlay[data-drawn=true]", timeout=60_000)
    assert {t["name"] for t in _plot_data(page, "id-overlay")} >= {"measured", "nonlinear"}
    _shot(page, "identify")
    # a reload restores the result from the server, and the job is in the Jobs list
    page.reload()
    page.wait_for_selector("body[data-ready=true]")
    page.wait_for_selector("[data-testid=identify-param-table]", timeout=30_000)
    item = page.locator("#jobs-list li[data-kind=identify][data-status=succeeded]")
    assert item.count() >= 1


def test_sweep_heatmaps(server, watched):
    page = watched.open(server, "sweeps")
    page.select_option("#sw-config", "pendulum")
    for g, (lo, hi, n) in {"amp": (0.1, 1.0, 3), "freq": (0.3, 1.0, 3)}.items():
        page.fill(f"#sw-{g}-lo", str(lo))
        page.fill(f"#sw-{g}-hi", str(hi))
        page.fill(f"#sw-{g}-n", str(n))
    page.click("#sw-start")
    _wait_job(page, "sw")
    page.wait_for_function("document.querySelectorAll('[data-testid=sweep-heatmap]').length"
                           " === 6 && document.getElementById('sw-heat-fit-omega_rel').data")
    heat = _plot_data(page, "sw-heat-rmse-theta_rel")[0]
    assert heat["type"] == "heatmap" and heat["n"] == 3 and heat["rows"] == 3
    titles = page.evaluate("""() => { const l = document.getElementById('sw-heat-thd-theta_rel')
        .layout; return [l.xaxis.title.text, l.yaxis.title.text]; }""")
    assert titles == ["frequency, Hz", "amplitude, N m"]
    _shot(page, "sweeps")
    # the Jobs list opens a finished job in its panel
    job_id = page.get_attribute("#sw-progress", "data-job-id")
    page.click("#tab-trials")
    page.click(f"#jobs-list li[data-job-id='{job_id}']")
    page.wait_for_selector("#panel-sweeps #sw-heat-fit-theta_rel")


def test_cancel_a_running_job(server, watched):
    page = watched.open(server, "sweeps")
    page.select_option("#sw-config", "swing")  # the slow one: shooting on a long mode
    page.fill("#sw-amp-n", "12")
    page.fill("#sw-freq-n", "12")
    page.click("#sw-start")
    page.wait_for_selector("#sw-cancel:visible")
    page.click("#sw-cancel")
    page.wait_for_selector("#sw-progress[data-status=cancelled]", timeout=60_000)


def test_gap_diagnosis(server, stored, watched):
    page = watched.open(server, "gap")
    page.select_option("#gap-config", "pendulum")
    page.wait_for_selector(f"#gap-train input[value='{stored['train_1']}']")
    page.check(f"#gap-train input[value='{stored['train_1']}']")
    page.check(f"#gap-train input[value='{stored['train_2']}']")
    page.check(f"#gap-validate input[value='{stored['validation']}']")
    page.select_option("#gap-discover", "always")
    page.click("#gap-start")
    _wait_job(page, "gap")
    # the verdict in words first, confidence explained beside it (issue 22)
    assert page.inner_text("#gap-verdict-sentence").startswith("Verdict:")
    assert "Confidence" in page.inner_text("#gap-confidence")
    # discovery asked for on trials without a gap: an honest refusal (issue 20)
    assert "No force beyond the catalogue" in page.inner_text("#gap-discovery")
    assert page.locator("#gap-candidates tbody tr").count() >= 1
    # the per-channel evidence, the score that decided and the stability test (issue 19)
    assert "Evidence carried by" in page.inner_text("#gap-evidence")
    assert page.locator("#gap-shrink tbody tr").count() == 2  # theta_rel, omega_rel
    assert "Decided by:" in page.inner_text("#gap-decided")
    # 40 s validation trials are too short to cut into a selection and a report part: the
    # held-out line says so, and the split's table shows the whole trial selecting
    assert page.inner_text("#gap-held-out").startswith("No held-out closure: the validation "
                                                       "trials are too short to cut")
    assert "Selection and report split" in page.inner_text("#gap-split")
    assert page.locator("#gap-parts tbody tr").count() == 1
    assert page.inner_text("#gap-parts td[data-col=report_s]") == "0"
    assert page.locator("#gap-floors tbody tr").count() == 2  # the floor per channel
    # 40 s trials are too short for the stability test's windows: it says so per trial
    stability = page.inner_text("#gap-stability-section")
    assert "Parameter stability" in stability and "too short" in stability
    page.wait_for_function("document.getElementById('gap-regimes').data?.length > 0")
    assert any(t["type"] == "bar" and t["n"] > 3 for t in _plot_data(page, "gap-bands"))
    # regimes as horizontal bars with short labels, the full range on hover
    regimes = page.evaluate("""() => document.getElementById('gap-regimes').data.map(t => ({
        orientation: t.orientation, labels: t.y, text: t.text}))""")
    assert all(t["orientation"] == "h" for t in regimes)
    assert max(len(x) for t in regimes for x in t["labels"]) <= 28
    assert all(x.startswith(("|", "reversal")) for t in regimes for x in t["labels"])
    assert all(len(tx) > len(lab) for t in regimes for tx, lab in zip(t["text"], t["labels"]))
    # the validation trial in time: measured and the baseline, on the page's cursor
    page.wait_for_selector("#gap-linked-plot[data-drawn=true]", timeout=60_000)
    assert page.get_attribute("#gap-linked-plot", "data-cursor") == "linked"
    assert "measured" in {t["name"] for t in _plot_data(page, "gap-linked-plot")}
    assert page.is_enabled("#gap-show3d")
    _shot(page, "gap", "#panel-gap")


def _found_force():
    """A discovery entry as the model writes it (shape of model.gap.discovery's)."""
    f = np.linspace(-0.3, 0.3, 400)
    res = f + 0.02 * np.sin(37.0 * f)
    return {"found": True, "joint": "pendulum", "formula": "-0.0145*abs(tau_s)*sign(omega_rel)",
            "terms": [{"kind": "abs_tau_s_coulomb", "expression": "abs(tau_s)*sign(omega_rel)",
                       "coefficient": -0.0145, "stderr": 0.0004}],
            "closure_pct": 99.2, "decided_by": "free_run",
            "closest_effect": {"effect": "stribeck_friction", "location": "pendulum",
                               "cosine": 0.41, "close": False},
            "force_check": {"trial": "validation_1", "joint": "pendulum", "found": f.tolist(),
                            "residual": res.tolist(), "slope": 1.0, "correlation": 0.99}}


def _held_out():
    """A split and a held-out entry of two effects as the model writes them (shape of
    model.gap.pipeline.split's and held_out's)."""
    split = {"report_share": 0.4, "rule": "each validation trial cut in time: the first part "
             "decides everything (effect, acceptance, ties, further effects), the last part "
             "only reports", "has_report_part": True,
             "parts": [{"trial": "validation_1", "selection_s": 450.0, "report_s": 300.0}]}
    models = [{"model": "quadratic_drag@pendulum", "closure_pct": 80.0,
               "closure_interval_pct": [75.0, 84.5], "share_pct": 80.0,
               "residual_to_floor": 4.1},
              {"model": "quadratic_drag@pendulum+input_delay@pendulum", "closure_pct": 95.9,
               "closure_interval_pct": [95.3, 96.6], "share_pct": 15.9,
               "residual_to_floor": 1.2}]
    held = {"part": "report", "seconds": 300.0, "blocks": 30, "block_s": 10.0, "level": 0.9,
            "baseline_residual_to_floor": 21.0,
            "baseline_residual_to_floor_interval": [18.2, 24.9], "models": models,
            "method": "paired block bootstrap over 10 s blocks of the report parts, 2000 "
                      "draws, 90 % percentile interval", "floor_methods": ["stated"],
            "closure_pct": 95.9, "closure_interval_pct": [95.3, 96.6]}
    return split, held


def test_gap_panel_shows_a_found_force(server, stored, watched):
    """The panel draws a discovery entry: the formula, its closure, the terms and the
    residual force against the found one; and a held-out closure of two effects with each
    one's share, and a widened bound (the entries are put into a real job's result on its
    way to the page)."""
    page = watched.open(server, "gap")

    def patch(route):
        response = route.fetch()
        try:
            body = response.json()
        except Exception:  # noqa: BLE001 - not JSON: pass it through
            return route.fulfill(response=response)
        if isinstance(body, dict) and isinstance(body.get("result"), dict) \
                and "verdict" in body["result"]:
            body["result"]["discovery"] = _found_force()
            body["result"]["verdict"]["discovery"] = {"found": True}
            body["result"]["split"], body["result"]["held_out"] = _held_out()
            body["result"]["baseline"]["bounds_widened"] = [
                {"parameter": "m_2", "at": "upper", "bounds_before": [0.5, 15.0],
                 "bounds_after": [0.5, 29.5], "value_before": 15.0, "value_after": 19.8}]
        route.fulfill(response=response, json=body)

    page.route("**/api/jobs/*", patch)
    page.select_option("#gap-config", "pendulum")
    page.wait_for_selector(f"#gap-train input[value='{stored['train_1']}']")
    page.check(f"#gap-train input[value='{stored['train_1']}']")
    page.check(f"#gap-validate input[value='{stored['validation']}']")
    page.select_option("#gap-discover", "never")
    page.click("#gap-start")
    # the panel may show the previous test's finished job until this one is queued
    page.wait_for_selector("#gap-progress[data-status=queued], "
                           "#gap-progress[data-status=running]", timeout=30_000)
    _wait_job(page, "gap")
    assert page.inner_text("#gap-discovery-formula") == "-0.0145*abs(tau_s)*sign(omega_rel)"
    sentence = page.inner_text("#gap-discovery-sentence")
    assert "pendulum joint" in sentence and "99.2 %" in sentence
    assert page.locator("#gap-discovery-terms tbody tr").count() == 1
    page.wait_for_function("document.getElementById('gap-discovery-plot').data?.length === 2")
    traces = _plot_data(page, "gap-discovery-plot")
    assert traces[0]["n"] == 400 and traces[1]["name"] == "equal"
    # the held-out closure with its interval, the split and each effect's share
    assert page.inner_text("#gap-held-out") == (
        "Held-out closure 95.9 % [95.3, 96.6] on the last 40 % of each validation trial, "
        "untouched by any choice.")
    assert page.inner_text("#gap-parts td[data-col=report_s]") == "300"
    assert "21 times its noise floor [18.2, 24.9]" in page.inner_text("#gap-held-out-detail")
    shares = page.locator("#gap-shares tbody tr")
    assert shares.count() == 2
    assert shares.nth(1).inner_text().split("\t")[:4] == [
        "input_delay at pendulum", "15.9", "95.9", "[95.3, 96.6]"]
    assert "Floor on the report part: stated." in page.inner_text("#gap-floor-method")
    assert page.inner_text("#gap-bounds-widened td[data-col=parameter]") == "m_2"


_CURSOR = """id => { const s = (document.getElementById(id).layout?.shapes || [])
    .find(x => x.name === 'cursor'); return s ? s.x0 : null; }"""


def _view_time(server):
    return httpx.get(f"{server}/api/view3d/state", timeout=10).json()["time"]


def _simulated_in_3d(server, stored, watched):
    """The validation trial simulated on the simulate panel and sent to the 3D view, the
    3D tab open (skips on a server without a 3D view)."""
    info = httpx.get(f"{server}/api/view3d", timeout=10)
    if info.status_code != 200 or not info.json().get("enabled"):
        pytest.skip(f"the server has no 3D view: {info.status_code} {info.text[:200]}")
    page = watched.open(server, "simulate")
    page.wait_for_selector(f"#sim-trial option[value='{stored['validation']}']", state="attached")
    page.check("#sim-source-trial")
    page.select_option("#sim-trial", stored["validation"])
    page.select_option("#sim-variant", "nonlinear")
    page.click("#sim-run")
    page.wait_for_selector("#sim-plot[data-drawn=true]", timeout=60_000)
    page.click("#sim-show3d")
    page.wait_for_function(
        "document.getElementById('sim-status3d').textContent.includes('frames')")
    page.click("#tab-view3d")
    return page


def test_one_time_cursor_for_the_3d_view_and_the_plots(server, stored, watched):
    """Scrub the 3D view's time: the rig seeks and every trajectory plot's cursor moves
    (the one beside the view and the simulate panel's); hover a plot: the 3D time changes;
    play: the plots follow the view."""
    page = _simulated_in_3d(server, stored, watched)
    page.wait_for_selector("#view3d-plot[data-drawn=true]", timeout=30_000)
    page.click("#view3d-pause")
    # scrub: the page's 3D time slider to 12.5 s
    page.eval_on_selector("#view3d-time", """s => { s.value = '12.5';
        s.dispatchEvent(new Event('input', { bubbles: true })); }""")
    page.wait_for_function(f"({_CURSOR})('view3d-plot') === 12.5", timeout=10_000)
    deadline = 300  # up to 30 s on a loaded machine: this waits for a state, times nothing
    while abs(_view_time(server) - 12.5) > 1e-6 and deadline:
        page.wait_for_timeout(100)
        deadline -= 1
    assert abs(_view_time(server) - 12.5) < 1e-6, "the 3D view did not seek"
    page.click("#tab-simulate")
    page.wait_for_function(f"({_CURSOR})('sim-plot') === 12.5", timeout=10_000)
    # hover the simulate plot near its right end: the cursor and the 3D time move there
    box = page.locator("#sim-plot .nsewdrag").first.bounding_box()
    page.mouse.move(box["x"] + 0.9 * box["width"], box["y"] + 0.5 * box["height"])
    page.wait_for_function(f"({_CURSOR})('sim-plot') > 25", timeout=10_000)
    hovered = page.evaluate(f"({_CURSOR})('sim-plot')")
    deadline = 300
    while abs(_view_time(server) - hovered) > 1e-6 and deadline:
        page.wait_for_timeout(100)
        deadline -= 1
    assert abs(_view_time(server) - hovered) < 1e-6, "hovering a plot did not move the rig"
    # play from the start: the view's own clock moves the plots' cursor
    page.click("#tab-view3d")
    page.click("#view3d-rewind")
    # the rewind is a request and a poll away: play only once the cursor is back near 0
    page.wait_for_function(f"({_CURSOR})('view3d-plot') < 1.0", timeout=30_000)
    page.click("#view3d-play")
    page.wait_for_function(f"({_CURSOR})('view3d-plot') > 1.0", timeout=20_000)
    first = page.evaluate(f"({_CURSOR})('view3d-plot')")
    page.wait_for_timeout(1500)
    assert page.evaluate(f"({_CURSOR})('view3d-plot')") > first + 0.5
    page.click("#view3d-pause")


def test_view3d_connects_and_draws(server, stored, watched):
    page = _simulated_in_3d(server, stored, watched)
    frame_el = page.wait_for_selector("#view3d-frame")
    # through the API's own port (one port to publish), not viser's second one
    assert frame_el.get_attribute("src").startswith(f"{server}/view3d/?")
    frame = frame_el.content_frame()
    frame.wait_for_selector("canvas", timeout=60_000)
    frame.wait_for_function("""() => [...document.querySelectorAll('canvas')].some(c => {
        const r = c.getBoundingClientRect(); return r.width > 0 && r.height > 0; })""",
                            timeout=60_000)
    assert "following" in page.inner_text("#view3d-following")
    page.wait_for_timeout(2500)  # let the scene render a few frames for the picture
    _shot(page, "3d")


def test_a_server_with_an_api_token(tmp_path, browser, csvs):
    """With IPWEC_API_TOKEN the page takes the token from its address once, keeps it, and
    asks for it when it has none; without it every /api call is refused."""
    with _serve(tmp_path, IPWEC_API_TOKEN="tok-123") as base:
        assert httpx.get(f"{base}/api/trials", timeout=10).status_code == 401
        r = httpx.post(f"{base}/api/trials", data={"config": "pendulum", "name": "t1"},
                       headers={"Authorization": "Bearer tok-123"},
                       files={"file": ("t1.csv", io.BytesIO(csvs["train_1"].read_bytes()),
                                       "text/csv")}, timeout=60)
        assert r.status_code == 201, r.text
        ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
        w = Watched(ctx.new_page())
        page = w.page
        page.goto(f"{base}/?token=tok-123#trials")
        page.wait_for_selector("body[data-ready=true]", timeout=30_000)
        page.wait_for_function("document.querySelector('#panel-trials').innerText"
                               ".includes('t1')", timeout=30_000)
        assert "token" not in page.url  # taken off the address bar
        assert page.evaluate("localStorage.getItem('ipwec-api-token')") == "tok-123"
        ctx.close()
        w.check()
        # a new browser profile without the token: the page asks, then works
        ctx = browser.new_context()
        w = Watched(ctx.new_page())
        w.refusals_expected(401)
        asked = []
        w.page.on("dialog", lambda d: (asked.append(d.message), d.accept("tok-123")))
        w.page.goto(f"{base}/#trials")
        w.page.wait_for_function("document.querySelector('#panel-trials').innerText"
                                 ".includes('t1')", timeout=30_000)
        assert asked and "API token" in asked[0]
        ctx.close()
        w.check()
