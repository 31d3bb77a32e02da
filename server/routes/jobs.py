"""Jobs: submit identify, sweep, gap and power jobs (202), follow, cancel, resubmit.

A job is queued in the store and run by the :class:`server.jobs.JobRunner` in a worker
process; these routes only check a request (so a bad one fails now, naming the field) and
read or flag the job's record.
"""

from __future__ import annotations

import asyncio
import json

from fastapi import APIRouter, HTTPException
from fastapi.responses import JSONResponse, StreamingResponse

from .. import bridge
from ..deps import SettingsDep, StoreDep
from ..schemas import (GapRequest, IdentifyRequest, JobPublic, JobWithResult, PowerRequest,
                       SweepRequest)
from ..settings import Settings
from ..store import TERMINAL, Store
from ..validation import check_grid, check_queue, check_trials

router = APIRouter(prefix="/api/jobs", tags=["jobs"])

_QUEUED = {202: {"model": JobPublic, "description": "queued"}}


def _submit(store: Store, settings: Settings, kind: str, body: dict) -> JSONResponse:
    check_queue(store, settings)
    return JSONResponse(status_code=202, content=store.add_job(kind, body))


@router.post("/identify", status_code=202, responses=_QUEUED)
def job_identify(req: IdentifyRequest, settings: SettingsDep, store: StoreDep):
    if bool(req.train) == bool(req.train_sets):
        raise HTTPException(422, "train: give the training trial ids in train, or a "
                                 "batch in train_sets (not both)")
    check_trials(store, req.config, req.train, "train")
    for k, ids in enumerate(req.train_sets or []):
        if not ids:
            raise HTTPException(422, f"train_sets[{k}]: give at least one trial id")
        check_trials(store, req.config, ids, f"train_sets[{k}]")
    check_trials(store, req.config, req.validate_, "validate")
    bridge.make_params(req.config, req.params, initial=True)  # refuse bad values now
    return _submit(store, settings, "identify", req.model_dump(by_alias=True))


@router.post("/sweep", status_code=202, responses=_QUEUED)
def job_sweep(req: SweepRequest, settings: SettingsDep, store: StoreDep):
    check_grid(req, "amplitudes", "frequencies", settings)
    return _submit(store, settings, "sweep", req.model_dump())


@router.post("/gap", status_code=202, responses=_QUEUED)
def job_gap(req: GapRequest, settings: SettingsDep, store: StoreDep):
    check_trials(store, req.config, req.train, "train")
    check_trials(store, req.config, req.validate_, "validate")
    if req.params:
        bridge.make_params(req.config, req.params)
    if req.effects:
        bridge.check_effects(req.config, req.effects)
    return _submit(store, settings, "gap", req.model_dump(by_alias=True))


@router.post("/power", status_code=202, responses=_QUEUED)
def job_power(req: PowerRequest, settings: SettingsDep, store: StoreDep):
    check_grid(req, "dampings", "frequencies", settings)
    return _submit(store, settings, "power", req.model_dump())


@router.get("", response_model=list[JobPublic])
def jobs(store: StoreDep, status: str | None = None):
    return store.jobs(status)


@router.get("/{jid}", response_model=JobWithResult)
def job(jid: str, store: StoreDep):
    return store.job(jid, with_result=True)


@router.delete("/{jid}", response_model=JobPublic)
def cancel(jid: str, store: StoreDep):
    """Cancel a job: a queued one at once, a running one at its next check (its worker
    is terminated if it does not stop within the runner's grace time)."""
    job = store.job(jid)
    if job["status"] in TERMINAL:
        return job
    return store.request_cancel(jid)


@router.post("/{jid}/resubmit", status_code=202, responses=_QUEUED)
def resubmit(jid: str, settings: SettingsDep, store: StoreDep):
    old = store.job(jid)
    if old["status"] not in ("failed", "cancelled"):
        raise HTTPException(409, f"job {jid} is {old['status']}; only failed or "
                                 "cancelled jobs are resubmitted")
    check_queue(store, settings)
    return JSONResponse(status_code=202, content=store.add_job(
        old["kind"], old["request"], resubmitted_from=jid))


async def _event_stream(store: Store, jid: str):
    """``data: {...}`` lines whenever the job's status, progress or message changes."""
    last = None
    while True:
        j = store.job(jid)
        state = (j["status"], round(j["progress"] or 0.0, 3), j["message"])
        if state != last:
            last = state
            payload = {k: j[k] for k in ("id", "status", "progress", "message", "error")}
            yield f"data: {json.dumps(payload)}\n\n"
        if j["status"] in TERMINAL:
            return
        await asyncio.sleep(0.25)


@router.get("/{jid}/events")
async def events(jid: str, store: StoreDep):
    """Server-sent events of the job until it ends (``?token=`` when the API has one)."""
    store.job(jid)
    return StreamingResponse(_event_stream(store, jid), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache"})
