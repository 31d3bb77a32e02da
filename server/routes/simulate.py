"""``POST /api/simulate``: a stored trial or a test signal, in the request when it is
small, else as a job (202)."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import JSONResponse

from .. import bridge
from ..deps import SettingsDep, StoreDep
from ..errors import responses
from ..schemas import JobQueued, SimulateRequest, SimulateResult
from ..validation import check_queue, check_simulate
from .jobs import LOCATION, queued

router = APIRouter(prefix="/api/simulate", tags=["simulate"])


ARROW = "application/vnd.apache.arrow.stream"
_ANSWERS = {200: {"content": {ARROW: {"schema": {"type": "string", "format": "binary"}}},
                  "description": "the trajectories (JSON, or an Arrow IPC stream with "
                                 "format=arrow or Accept: " + ARROW + ")"},
            202: {"model": JobQueued, "description": "too long to simulate in the request: "
                  "queued as a job (Location names it)", "headers": LOCATION}}


@router.post("", response_model=SimulateResult, responses=_ANSWERS | responses(404, 422, 429),
             summary="Simulate a stored trial or a test signal")
def simulate(req: SimulateRequest, request: Request, settings: SettingsDep, store: StoreDep,
             format: Literal["json", "arrow"] | None = Query(
                 None, description="the answer's format (default: the Accept header's, "
                                   "else JSON)")):
    """Trajectories (decimated to about 2500 points unless ``decimate`` says) and, for a
    trial, its scores; more than the server's synchronous limit of samples becomes a
    job (202)."""
    body = req.model_dump()
    # the trial or signal, parameters and effects: checked now, also for what becomes a job
    n = check_simulate(store, req)
    if n > settings.sync_samples:
        check_queue(store, settings)
        job = store.add_job("simulate", body)
        return queued({**job, "detail": (
            f"{int(n)} samples is more than the {settings.sync_samples} simulated "
            "synchronously: follow the job")})
    trial = store.load_trial(req.trial_id) if req.trial_id else None
    if format == "arrow" or (format is None and ARROW in request.headers.get("accept", "")):
        return Response(bridge.simulate(body, trial, arrow=True), media_type=ARROW)
    # plain json.dumps: FastAPI's encoder walks every float of the trajectories
    return JSONResponse(bridge.simulate(body, trial))
