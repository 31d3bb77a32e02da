"""``POST /api/simulate``: a stored trial or a test signal, in the request when it is
small, else as a job (202)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from fastapi.responses import JSONResponse

from .. import bridge
from ..deps import SettingsDep, StoreDep
from ..schemas import SimulateRequest
from ..store import Store
from ..validation import check_queue

router = APIRouter(prefix="/api/simulate", tags=["simulate"])


def _samples(req: SimulateRequest, store: Store) -> float:
    """How many samples the simulation has (the trial's, or duration x rate)."""
    if (req.trial_id is None) == (req.signal is None):
        raise HTTPException(422, "give either trial_id or signal")
    if req.trial_id is not None:
        rec = store.trial(req.trial_id)
        if rec["config"] != req.config:
            raise HTTPException(422, f"trial_id: trial {req.trial_id} is a "
                                     f"{rec['config']} trial, not {req.config}")
        return rec["n"]
    sig = req.signal or {}
    try:
        return float(sig.get("duration", 60.0)) * float(sig.get("rate", 1000.0))
    except (TypeError, ValueError):
        raise HTTPException(422, "signal.duration and signal.rate must be numbers") from None


@router.post("")
def simulate(req: SimulateRequest, settings: SettingsDep, store: StoreDep):
    body = req.model_dump()
    n = _samples(req, store)
    if n > settings.sync_samples:
        check_queue(store, settings)
        job = store.add_job("simulate", body)
        return JSONResponse(status_code=202, content={**job, "detail": (
            f"{int(n)} samples is more than the {settings.sync_samples} simulated "
            "synchronously: follow the job")})
    trial = store.load_trial(req.trial_id) if req.trial_id else None
    # plain json.dumps: FastAPI's encoder walks every float of the trajectories
    return JSONResponse(bridge.simulate(body, trial))
