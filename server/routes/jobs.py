"""Jobs: submit identify, sweep, gap and power jobs (202 with ``Location``), list them a
page at a time, follow, cancel (POST .../cancel), delete a finished one, resubmit.

A job is queued in the store and run by the :class:`server.jobs.JobRunner` in a worker
process; these routes only check a request (so a bad one fails now, naming the field) and
read or flag the job's record.
"""

from __future__ import annotations

import asyncio
import json
from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Path, Query, Request, Response
from fastapi.responses import JSONResponse, StreamingResponse

from ..deps import SettingsDep, StoreDep
from ..errors import responses
from ..head import HEAD_KEY
from ..schemas import (GapRequest, IdentifyRequest, JobKind, JobPage, JobPublic, JobQueued,
                       JobStatus, JobWithResult, PowerRequest, SweepRequest)
from ..settings import Settings
from ..store import TERMINAL, NotFound, Store
from ..validation import check_gap, check_grid, check_identify, check_input, check_queue

router = APIRouter(prefix="/api/jobs", tags=["jobs"])

LOCATION = {"Location": {"description": "the job: /api/jobs/{id}", "schema": {"type": "string"}}}
_QUEUED = {202: {"model": JobQueued, "description": "queued; Location names the job",
                 "headers": LOCATION},
           **responses(404, 422, 429)}


def queued(job: dict) -> JSONResponse:
    """202 with the job and its ``Location``."""
    return JSONResponse(status_code=202, content=job,
                        headers={"Location": f"/api/jobs/{job['id']}"})


def _submit(store: Store, settings: Settings, kind: str, body: dict) -> JSONResponse:
    check_queue(store, settings)
    return queued(store.add_job(kind, body))


@router.post("/identify", status_code=202, responses=_QUEUED, response_model=JobQueued,
             summary="Queue a parameter identification (one, or a batch of sets)")
def job_identify(req: IdentifyRequest, settings: SettingsDep, store: StoreDep):
    """Every field is checked now (trial ids, their configuration and channels, free and
    fixed names, parameter values): a request the worker would refuse is a 4xx naming
    the field, not a failed job."""
    check_identify(store, req)
    body = req.model_dump(by_alias=True)
    if body["train"] is None:  # a batch: train [] in the stored request, as before
        body["train"] = []
    return _submit(store, settings, "identify", body)


@router.post("/sweep", status_code=202, responses=_QUEUED, response_model=JobQueued,
             summary="Queue a linear-validity sweep over amplitude x frequency")
def job_sweep(req: SweepRequest, settings: SettingsDep, store: StoreDep):
    check_input(req.config, req.input)
    check_grid(req, "amplitudes", "frequencies", settings)
    return _submit(store, settings, "sweep", req.model_dump())


@router.post("/gap", status_code=202, responses=_QUEUED, response_model=JobQueued,
             summary="Queue a sim-to-real gap diagnosis")
def job_gap(req: GapRequest, settings: SettingsDep, store: StoreDep):
    check_gap(store, req)
    return _submit(store, settings, "gap", req.model_dump(by_alias=True))


@router.post("/power", status_code=202, responses=_QUEUED, response_model=JobQueued,
             summary="Queue an absorbed-power map over PTO damping x frequency")
def job_power(req: PowerRequest, settings: SettingsDep, store: StoreDep):
    check_grid(req, "dampings", "frequencies", settings)
    return _submit(store, settings, "power", req.model_dump())


@router.get("", response_model=JobPage, responses=responses(422),
            summary="List jobs, oldest first, a page at a time")
def jobs(store: StoreDep, status: JobStatus | None = None, kind: JobKind | None = None,
         limit: int | None = Query(None, ge=1, le=1000), offset: int = Query(0, ge=0,
                                                                            le=10**9)):
    items, total = store.jobs(status, kind, limit=limit, offset=offset)
    return {"items": items, "total": total, "limit": limit, "offset": offset}


JobId = Annotated[str, Path(min_length=1, max_length=64)]


@router.get("/{jid}", response_model=JobWithResult, responses=responses(404),
            summary="A job, with its result once it succeeded")
def job(jid: JobId, store: StoreDep):
    return store.job(jid, with_result=True)


@router.post("/{jid}/cancel", response_model=JobPublic, responses=responses(404, 409),
             summary="Cancel a queued or running job")
def cancel(jid: JobId, store: StoreDep):
    """A queued job is cancelled at once, a running one at its next check (its worker is
    terminated if it does not stop within the runner's grace time); 409 for a job that
    has already finished."""
    job = store.request_cancel(jid)
    if job is None:
        raise HTTPException(409, f"job {jid} has already {store.job(jid)['status']}; nothing "
                                 "to cancel")
    return job


@router.delete("/{jid}", status_code=204, responses=responses(404, 409),
               summary="Delete a finished job and its result")
def delete(jid: JobId, store: StoreDep):
    """Removes the job's record and result; 409 while it is queued or running (cancel it
    first with POST /api/jobs/{id}/cancel)."""
    try:
        store.delete_job(jid)
    except ValueError as exc:
        raise HTTPException(409, f"{exc}: cancel it first (POST /api/jobs/{jid}/cancel)") \
            from None
    return Response(status_code=204)


@router.post("/{jid}/resubmit", status_code=202, responses=_QUEUED | responses(404, 409, 429),
             response_model=JobQueued, summary="Queue a failed or cancelled job again")
def resubmit(jid: JobId, settings: SettingsDep, store: StoreDep):
    old = store.job(jid)
    if old["status"] not in ("failed", "cancelled"):
        raise HTTPException(409, f"job {jid} is {old['status']}; only failed or "
                                 "cancelled jobs are resubmitted")
    check_queue(store, settings)
    return queued(store.add_job(old["kind"], old["request"], resubmitted_from=jid))


def _sse(jid: str, ev: dict) -> str:
    payload = {"id": jid, **{k: ev[k] for k in ("status", "progress", "message", "error",
                                                "time")}}
    return f"id: {ev['seq']}\ndata: {json.dumps(payload)}\n\n"


async def _event_stream(store: Store, jid: str, after: int = 0):
    """The job's recorded events after ``after`` (all of them from its start, by default),
    then each new one as it is recorded, until the job ends. The record is read before
    the events: an event is committed with the state it records, so a job seen finished
    has its last event among those read."""
    last = None
    while True:
        try:
            j = store.job(jid)
        except NotFound:  # deleted (it had finished): the stream ends
            return
        for ev in store.events(jid, after):
            after = ev["seq"]
            state = (ev["status"], ev["progress"], ev["message"])
            if state != last:
                last = state
                yield _sse(jid, ev)
        if j["status"] in TERMINAL:
            if last is None or last[0] != j["status"]:  # a job stored without events
                yield _sse(jid, {**j, "seq": after, "time": j["finished"]})
            return
        await asyncio.sleep(0.25)


_EVENT = {"type": "object", "required": ["data"],
          "properties": {"id": {"type": "string", "description": "the event's sequence "
                                "number (Last-Event-ID resumes after it)"},
                         "data": {"type": "string", "description": "JSON: id, status, "
                                  "progress, message, error, time"}}}
_STREAM = {200: {"content": {"text/event-stream": {"schema": _EVENT}},
                 "description": "every recorded state of the job from its start (queued, "
                                "running, each progress report) as data: {id, status, "
                                "progress, message, error, time} lines, until it ends"}}


@router.get("/{jid}/events", responses=_STREAM | responses(404),
            response_class=StreamingResponse, summary="Follow a job (server-sent events)")
async def events(jid: JobId, store: StoreDep, request: Request,
                 last_event_id: Annotated[str | None, Header(
                     max_length=40, description="resume after this event, the id: of the "
                     "last one received (what EventSource sends when it reconnects); "
                     "anything but a number starts from the first")] = None):
    """Server-sent events of the job until it ends (``?token=`` when the API has one):
    every state it has been in since it was queued, then each new one as it happens, so
    a client that connects late (or after the end) still sees every progress report."""
    store.job(jid)
    headers = {"Cache-Control": "no-cache"}
    if request.scope.get(HEAD_KEY):  # HEAD: the headers alone, no stream held open
        return Response(media_type="text/event-stream", headers=headers)
    v = last_event_id or ""
    after = int(v) if v.isascii() and v.isdigit() else 0
    return StreamingResponse(_event_stream(store, jid, after),
                             media_type="text/event-stream", headers=headers)
