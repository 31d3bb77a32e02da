"""The dashboard playing a 750 s system trial in the 3D view at 1x, with the plots' cursor
following: is the page responsive? Run: python benchmarks/dashboard.py [--seconds 20]

Starts a real ``ipwec serve`` with its 3D view, uploads an emulated 750 s ``system`` trial
(750 000 rows at 1 kHz), and in headless chromium (Debian's, through playwright) simulates
it on the simulate panel, sends it to the 3D view and plays it at 1x on the 3D tab, where
the followed trajectory's plot sits beside the view. While it plays, a PerformanceObserver
of ``longtask`` entries (tasks of 50 ms and more on the main thread) records every long
task of the page and of the viser frame inside it. The baseline in the same run is the
same page for the same time with the view paused. Target: no long task over 200 ms while
playing. It also checks that the plot's cursor kept up with the view's clock.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import httpx

import model
from model.data.bench import bench_trials
from model.data.trials import write_trial
from server.launch import LiveServer, free_port

OBSERVE = """() => { window.__longtasks = [];
  new PerformanceObserver((list) => { for (const e of list.getEntries())
    window.__longtasks.push(e.duration); }).observe({ type: "longtask" }); }"""
CURSOR = """() => { const s = (document.getElementById('view3d-plot').layout?.shapes || [])
    .find(x => x.name === 'cursor'); return s ? s.x0 : null; }"""
#: the plot's cursor and the view's own clock, read in the same moment
BOTH = """async () => { const c = (%s)();
  const s = await (await fetch('/api/view3d/state')).json(); return [c, s.time]; }""" % CURSOR
#: the instrument's check: a 250 ms busy loop on the page's main thread
BUSY = """() => setTimeout(() => { const t = performance.now();
  while (performance.now() - t < 250) {} }, 50)"""


def _tasks(page) -> list[float]:
    out = []
    for frame in page.frames:
        try:
            out += frame.evaluate("() => window.__longtasks || []")
        except Exception:  # noqa: BLE001 - a frame that went away
            pass
    return out


def _observe(page) -> None:
    for frame in page.frames:
        frame.evaluate(OBSERVE)


def _measure(page, seconds: float) -> list[float]:
    _observe(page)
    page.wait_for_timeout(seconds * 1000)
    return _tasks(page)


def _open_playing(page, base: str, tid: str) -> None:
    page.goto(f"{base}/#simulate")
    page.wait_for_selector("body[data-ready=true]", timeout=60_000)
    page.select_option("#sim-config", "system")
    page.wait_for_selector(f"#sim-trial option[value='{tid}']", state="attached")
    page.check("#sim-source-trial")
    page.select_option("#sim-trial", tid)
    page.select_option("#sim-variant", "nonlinear")
    page.click("#sim-run")
    page.wait_for_selector("#sim-plot[data-drawn=true]", timeout=600_000)
    page.click("#sim-show3d")
    page.wait_for_function(
        "document.getElementById('sim-status3d').textContent.includes('frames')")
    page.click("#tab-view3d")
    page.wait_for_selector("#view3d-plot[data-drawn=true]", timeout=60_000)
    frame = page.wait_for_selector("#view3d-frame").content_frame()
    frame.wait_for_selector("canvas", timeout=60_000)
    page.wait_for_timeout(3000)  # the scene arrives and renders


def _summary(name: str, tasks: list[float], seconds: float) -> str:
    worst = max(tasks) if tasks else 0.0
    return (f"{name:>8}: {len(tasks)} long tasks in {seconds:.0f} s, longest "
            f"{worst:.0f} ms, total {sum(tasks):.0f} ms")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="time played (and paused)")
    ap.add_argument("--duration", type=float, default=750.0, help="trial length, s")
    args = ap.parse_args()
    chromium = shutil.which("chromium")
    if chromium is None:
        print("chromium is not installed (apt-get install -y chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="ipwec-dash-bench-") as tmp:
        trial = bench_trials("system", model.default_params("system"), seed=9,
                             duration=args.duration)["validation"]
        path = write_trial(Path(tmp) / "long.csv", trial)
        env = {"IPWEC_VIEW3D": "1", "IPWEC_VIEW3D_PORT": str(free_port())}
        with LiveServer(Path(tmp) / "data", workers=1, env=env) as server:
            with open(path, "rb") as fh:
                rec = httpx.post(f"{server.url}/api/trials/raw", params={
                    "config": "system", "name": "750 s"}, content=fh, timeout=120).json()
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium, headless=True,
                                            args=["--no-sandbox"])
                page = browser.new_page(viewport={"width": 1400, "height": 1000})
                t0 = time.perf_counter()
                _open_playing(page, server.url, rec["id"])
                print(f"{trial.n}-row system trial simulated, drawn and sent to the 3D "
                      f"view in {time.perf_counter() - t0:.1f} s")
                page.click("#view3d-pause")
                page.wait_for_timeout(500)
                _observe(page)
                page.evaluate(BUSY)
                page.wait_for_timeout(1000)
                check = _tasks(page)
                paused = _measure(page, args.seconds)
                page.click("#view3d-rewind")
                page.click("#view3d-play")
                page.wait_for_timeout(2000)  # the page's clock has caught up with the play
                start = page.evaluate(CURSOR)
                playing = _measure(page, args.seconds)
                end, clock = page.evaluate(BOTH)
                browser.close()
    print(f"instrument check: a 250 ms busy loop on the page was recorded as "
          f"{', '.join(f'{x:.0f} ms' for x in check) or 'nothing (the observer is blind)'}")
    print(_summary("paused", paused, args.seconds))
    print(_summary("playing", playing, args.seconds))
    moved = (end or 0.0) - (start or 0.0)
    print(f"the plot's cursor moved {moved:.1f} s in {args.seconds:.0f} s at 1x; at the end "
          f"it showed {end:.2f} s where the view's clock said {clock:.2f} s")
    worst = max(playing) if playing else 0.0
    print(f"target: no long task over 200 ms while playing: "
          f"{'met' if worst <= 200 else 'MISSED'} (longest {worst:.0f} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
