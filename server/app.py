"""The REST API (FastAPI). Create it with :func:`create_app`; ``ipwec serve`` runs it.

Every answer to a bad request is a 4xx with ``{"detail": "..."}`` naming the field, row
or column; nothing a user sends reaches a 500. Long work runs as jobs (:mod:`server.jobs`).
"""

from __future__ import annotations

import asyncio
import hmac
import json
import time
from contextlib import asynccontextmanager
from typing import Any, Literal

from fastapi import FastAPI, File, Form, HTTPException, Query, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, StreamingResponse
from pydantic import BaseModel, Field

from model.core.errors import IpwecError

from . import bridge
from .jobs import JobRunner
from .settings import Settings
from .store import TERMINAL, NotFound, Store

__all__ = ["create_app"]

Config = Literal["swing", "pendulum", "system"]
Grid = list[float] | dict[str, float]


class SimulateRequest(BaseModel):
    config: Config
    variant: Literal["nonlinear", "linear"] = "nonlinear"
    params: dict[str, float] | None = None
    trial_id: str | None = None
    signal: dict[str, Any] | None = Field(None, description="{kind: sine|multisine|noise, "
                                          "duration, rate, input, amplitude, frequency, rms, "
                                          "seed}")
    decimate: int | None = Field(None, ge=1, le=100_000)


class IdentifyRequest(BaseModel):
    config: Config
    train: list[str] = Field(default_factory=list)
    train_sets: list[list[str]] | None = Field(
        None, min_length=1, max_length=64,
        description="a batch: one identification per set of trial ids (instead of train)")
    validate_: list[str] = Field(default_factory=list, alias="validate")
    free: list[str] | None = None
    fixed: list[str] | None = None
    params: dict[str, float] | None = None

    model_config = {"populate_by_name": True}


class SweepRequest(BaseModel):
    config: Config
    input: Literal["tau_swing", "tau_gen"] | None = None
    amplitudes: Grid
    frequencies: Grid
    params: dict[str, float] | None = None


class GapRequest(BaseModel):
    config: Config
    train: list[str] = Field(min_length=1)
    validate_: list[str] = Field(min_length=1, alias="validate")
    params: dict[str, float] | None = None
    effects: list[str] | None = None

    model_config = {"populate_by_name": True}


class PowerRequest(BaseModel):
    config: Literal["system"] = "system"
    dampings: Grid
    frequencies: Grid
    amplitude: float = Field(2.0, gt=0, le=200)
    params: dict[str, float] | None = None


def _grid_size(spec) -> int:
    if isinstance(spec, dict):
        try:
            return int(spec.get("n", 0))
        except (TypeError, ValueError):
            return 0
    return len(spec)


def create_app(settings: Settings | None = None, *, start_jobs: bool = True) -> FastAPI:
    settings = settings or Settings.from_env()
    store = Store(settings.data_dir)

    @asynccontextmanager
    async def lifespan(app):
        app.state.recovered = store.recover()
        if settings.load_samples:
            from .samples import load_samples_async
            app.state.samples_thread = load_samples_async(store)
        runner = (JobRunner(store, workers=settings.workers,
                            scheduler=settings.dask_scheduler) if start_jobs else None)
        if runner is not None:
            runner.start()
        app.state.runner = runner
        app.state.view3d = None
        if settings.view3d:
            try:
                from .view3d import View3D
                app.state.view3d = View3D(settings.host, settings.view3d_port)
            except Exception as exc:  # the API works without the 3D view
                app.state.view3d_error = f"3D view not started: {exc!r}"
        yield
        if runner is not None:
            runner.stop()
        if app.state.view3d is not None:
            app.state.view3d.stop()

    app = FastAPI(title="ipwec", version="0.1.0", lifespan=lifespan,
                  description="Models, identification and gap diagnosis of the "
                  "inverted-pendulum wave energy converter bench.")
    app.state.store = store
    app.state.settings = settings

    if settings.api_token:
        token = settings.api_token.encode()

        @app.middleware("http")
        async def _require_token(request: Request, call_next):
            # every /api call; the event streams (EventSource sends no headers) may pass
            # it as ?token=
            path = request.url.path
            if path == "/api" or path.startswith("/api/"):  # not /api.js, the page's module
                auth = request.headers.get("authorization", "")
                given = (auth[7:] if auth.lower().startswith("bearer ") else
                         request.headers.get("x-api-token") or
                         request.query_params.get("token") or "")
                if not hmac.compare_digest(given.encode(), token):
                    return JSONResponse(status_code=401, content={
                        "detail": "Authorization: missing or wrong API token; send "
                                  "'Authorization: Bearer <IPWEC_API_TOKEN>'"},
                        headers={"WWW-Authenticate": "Bearer"})
            return await call_next(request)

    @app.exception_handler(IpwecError)
    async def _model_error(request: Request, exc: IpwecError):
        return JSONResponse(status_code=422, content={"detail": str(exc)})

    @app.exception_handler(NotFound)
    async def _not_found(request: Request, exc: NotFound):
        return JSONResponse(status_code=404, content={"detail": f"no record with id {exc}"})

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        parts = []
        for e in exc.errors():
            loc = ".".join(str(x) for x in e.get("loc", ()) if x != "body")
            parts.append(f"{loc}: {e.get('msg')}")
        return JSONResponse(status_code=422, content={"detail": "; ".join(parts)})

    # ---- basics ------------------------------------------------------------------------
    @app.get("/api/health")
    def health():
        runner = app.state.runner
        return {"status": "ok", "time": time.time(),
                "jobs_running": len(runner.running) if runner else 0,
                "data_dir": str(store.root),
                "executor": (f"dask {settings.dask_scheduler}" if settings.dask_scheduler
                             else "local worker processes"),
                "auth": bool(settings.api_token)}

    @app.get("/api/params/{config}")
    def params(config: Config):
        return bridge.params_info(config)

    @app.get("/api/modes/{config}")
    def modes(config: Config):
        return bridge.modes(config, None)

    @app.post("/api/modes/{config}")
    def modes_for(config: Config, values: dict[str, float]):
        return bridge.modes(config, values)

    @app.get("/api/frequency-response/{config}")
    def frequency_response(config: Config, fmin: float = Query(0.05, gt=0),
                           fmax: float = Query(3.0, gt=0), n: int = Query(300, ge=2, le=5000)):
        return bridge.frequency_response(config, None, fmin, fmax, n)

    # ---- trials ------------------------------------------------------------------------
    @app.post("/api/trials", status_code=201)
    async def upload(file: UploadFile = File(...), config: str = Form(...),
                     name: str | None = Form(None), mapping: str | None = Form(None)):
        from model.core.configs import check_config
        from model.data.trials import read_trial

        check_config(config)
        data = await file.read(settings.max_upload_bytes + 1)
        if len(data) > settings.max_upload_bytes:
            raise HTTPException(413, f"file: larger than the {settings.max_upload_bytes} "
                                     f"bytes this server accepts")
        rows = data.count(b"\n")
        if rows > settings.max_rows + 50:
            raise HTTPException(413, f"file: {rows} rows, more than the {settings.max_rows} "
                                     f"this server accepts")
        try:
            mp = json.loads(mapping) if mapping else None
        except json.JSONDecodeError:
            raise HTTPException(422, "mapping: not valid JSON (expected {\"role\": "
                                     "\"column[unit]\"})") from None
        if mp is not None and not (isinstance(mp, dict) and all(
                isinstance(k, str) and isinstance(v, str) for k, v in mp.items())):
            raise HTTPException(422, "mapping: expected an object of role -> column")
        # parsing and storing are CPU work: off the event loop, so other requests go on
        trial = await run_in_threadpool(read_trial, data, config=config, mapping=mp)
        label = (name or file.filename or "trial").strip()[:120] or "trial"
        return await run_in_threadpool(store.add_trial, trial, label)

    @app.get("/api/trials")
    def trials():
        return store.trials()

    @app.get("/api/trials/{tid}")
    def trial(tid: str):
        return store.trial(tid)

    @app.get("/api/trials/{tid}/data")
    def trial_data(tid: str, decimate: int = Query(1, ge=1, le=100_000),
                   t0: float | None = None, t1: float | None = None,
                   max_points: int = Query(200_000, ge=10, le=2_000_000)):
        tr = store.load_trial(tid)
        import numpy as np

        sel = np.ones(tr.n, bool)
        if t0 is not None:
            sel &= tr.t >= t0
        if t1 is not None:
            sel &= tr.t <= t1
        idx = np.flatnonzero(sel)
        every = max(decimate, int(np.ceil(idx.size / max_points)))
        idx = idx[::every]
        return {"id": tid, "decimate": every, "t": tr.t[idx].tolist(),
                "columns": {k: v[idx].tolist() for k, v in tr.columns.items()}}

    @app.delete("/api/trials/{tid}", status_code=204)
    def delete_trial(tid: str):
        store.delete_trial(tid)

    # ---- simulate ----------------------------------------------------------------------
    @app.post("/api/simulate")
    def simulate(req: SimulateRequest):
        body = req.model_dump()
        if (req.trial_id is None) == (req.signal is None):
            raise HTTPException(422, "give either trial_id or signal")
        if req.trial_id is not None:
            rec = store.trial(req.trial_id)
            if rec["config"] != req.config:
                raise HTTPException(422, f"trial_id: trial {req.trial_id} is a "
                                         f"{rec['config']} trial, not {req.config}")
            n = rec["n"]
        else:
            sig = req.signal or {}
            try:
                n = float(sig.get("duration", 60.0)) * float(sig.get("rate", 1000.0))
            except (TypeError, ValueError):
                raise HTTPException(422, "signal.duration and signal.rate must be numbers")
        if n > settings.sync_samples:
            _check_queue()
            job = store.add_job("simulate", body)
            return JSONResponse(status_code=202, content={**job, "detail": (
                f"{int(n)} samples is more than the {settings.sync_samples} simulated "
                "synchronously: follow the job")})
        trial_obj = store.load_trial(req.trial_id) if req.trial_id else None
        # plain json.dumps: FastAPI's encoder walks every float of the trajectories
        return JSONResponse(bridge.simulate(body, trial_obj))

    # ---- jobs --------------------------------------------------------------------------
    def _check_queue():
        if store.count_jobs(("queued",)) >= settings.max_queue:
            raise HTTPException(429, f"the job queue is full ({settings.max_queue} queued); "
                                     "try again when some have run")

    def _check_trials(config, ids, field):
        for i in ids:
            try:
                rec = store.trial(i)
            except NotFound:
                raise HTTPException(404, f"{field}: no trial with id {i}") from None
            if rec["config"] != config:
                raise HTTPException(422, f"{field}: trial {i} is a {rec['config']} trial, "
                                         f"not {config}")

    def _submit(kind, body):
        _check_queue()
        job = store.add_job(kind, body)
        return JSONResponse(status_code=202, content=job)

    @app.post("/api/jobs/identify", status_code=202)
    def job_identify(req: IdentifyRequest):
        if bool(req.train) == bool(req.train_sets):
            raise HTTPException(422, "train: give the training trial ids in train, or a "
                                     "batch in train_sets (not both)")
        _check_trials(req.config, req.train, "train")
        for k, ids in enumerate(req.train_sets or []):
            if not ids:
                raise HTTPException(422, f"train_sets[{k}]: give at least one trial id")
            _check_trials(req.config, ids, f"train_sets[{k}]")
        _check_trials(req.config, req.validate_, "validate")
        bridge.make_params(req.config, req.params, initial=True)  # refuse bad values now
        return _submit("identify", req.model_dump(by_alias=True))

    def _check_grid(req, rows: str, cols: str):
        """Refuse a grid job's request now: its size, its grids and its parameters."""
        a, b = getattr(req, rows), getattr(req, cols)
        n_rows, n_cols = _grid_size(a), _grid_size(b)
        if n_rows * n_cols > settings.max_grid_points:
            raise HTTPException(422, f"{rows} x {cols}: {n_rows} x {n_cols} points, more "
                                     f"than the {settings.max_grid_points} allowed")
        bridge.grid(a, rows)
        bridge.grid(b, cols)
        bridge.make_params(req.config, req.params)

    @app.post("/api/jobs/sweep", status_code=202)
    def job_sweep(req: SweepRequest):
        _check_grid(req, "amplitudes", "frequencies")
        return _submit("sweep", req.model_dump())

    @app.post("/api/jobs/gap", status_code=202)
    def job_gap(req: GapRequest):
        _check_trials(req.config, req.train, "train")
        _check_trials(req.config, req.validate_, "validate")
        if req.params:
            bridge.make_params(req.config, req.params)
        if req.effects:
            from model.gap.screen import candidate_list
            candidate_list(req.config, req.effects)
        return _submit("gap", req.model_dump(by_alias=True))

    @app.post("/api/jobs/power", status_code=202)
    def job_power(req: PowerRequest):
        _check_grid(req, "dampings", "frequencies")
        return _submit("power", req.model_dump())

    @app.get("/api/jobs")
    def jobs(status: str | None = None):
        return store.jobs(status)

    @app.get("/api/jobs/{jid}")
    def job(jid: str):
        return store.job(jid, with_result=True)

    @app.delete("/api/jobs/{jid}")
    def cancel(jid: str):
        job = store.job(jid)
        if job["status"] in TERMINAL:
            return job
        return store.request_cancel(jid)

    @app.post("/api/jobs/{jid}/resubmit", status_code=202)
    def resubmit(jid: str):
        old = store.job(jid)
        if old["status"] not in ("failed", "cancelled"):
            raise HTTPException(409, f"job {jid} is {old['status']}; only failed or "
                                     "cancelled jobs are resubmitted")
        _check_queue()
        return JSONResponse(status_code=202, content=store.add_job(
            old["kind"], old["request"], resubmitted_from=jid))

    @app.get("/api/jobs/{jid}/events")
    async def events(jid: str):
        store.job(jid)

        async def stream():
            last = None
            while True:
                j = store.job(jid)
                state = (j["status"], round(j["progress"] or 0.0, 3), j["message"])
                if state != last:
                    last = state
                    payload = {k: j[k] for k in ("id", "status", "progress", "message",
                                                 "error")}
                    yield f"data: {json.dumps(payload)}\n\n"
                if j["status"] in TERMINAL:
                    return
                await asyncio.sleep(0.25)

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache"})

    # ---- 3D view -----------------------------------------------------------------------
    @app.get("/api/view3d")
    def view3d_info():
        v = getattr(app.state, "view3d", None)
        if v is None:
            return {"enabled": False, "url": None, "port": None,
                    "detail": getattr(app.state, "view3d_error", "the 3D view is off")}
        return {"enabled": True, "url": v.url, "port": v.port, "frames_drawn": v.frames_drawn}

    def _view():
        v = getattr(app.state, "view3d", None)
        if v is None:
            raise HTTPException(409, "the 3D view is not running on this server")
        return v

    @app.post("/api/view3d/scene")
    def view3d_scene(req: SceneRequest):
        v = _view()
        if len(req.t) > 200_000:
            raise HTTPException(413, "t: more than 200000 samples; decimate the trajectory")
        try:
            n = v.show(req.config, req.t, req.simulated or {}, req.measured, req.params,
                       req.title or "")
        except ValueError as exc:
            raise HTTPException(422, str(exc)) from None
        return {"ok": True, "frames": n}

    @app.post("/api/view3d/control")
    def view3d_control(req: ControlRequest):
        return _view().control(req.action, req.time, req.speed)

    # ---- the dashboard (static files; the API routes above take precedence) -----------
    _mount_frontend(app)
    return app


class SceneRequest(BaseModel):
    config: Config
    t: list[float] = Field(min_length=1)
    simulated: dict[str, list[float]] | None = None
    measured: dict[str, list[float]] | None = None
    params: dict[str, float] | None = None
    title: str | None = Field(None, max_length=200)


class ControlRequest(BaseModel):
    action: Literal["play", "pause"] | None = None
    time: float | None = None
    speed: float | None = Field(None, gt=0, le=100)


def _mount_frontend(app: FastAPI) -> None:
    from pathlib import Path

    from fastapi.responses import FileResponse
    from fastapi.staticfiles import StaticFiles

    plotly_js = None
    try:
        import plotly

        cand = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
        plotly_js = cand if cand.exists() else None
    except ImportError:
        pass

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def _plotly():
        if plotly_js is None:
            raise HTTPException(404, "plotly.js is not installed with the plotly package")
        return FileResponse(plotly_js, media_type="application/javascript")

    root = Path(__file__).resolve().parent.parent / "frontend"
    if (root / "index.html").exists():
        app.mount("/", StaticFiles(directory=root, html=True), name="frontend")
