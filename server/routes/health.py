"""``GET /api/health``: is the server up, how busy, where its data live."""

from __future__ import annotations

import time

from fastapi import APIRouter

from ..deps import RunnerDep, SettingsDep, StoreDep
from ..errors import responses
from ..schemas import Health

router = APIRouter(prefix="/api/health", tags=["health"])


@router.get("", response_model=Health, responses=responses(),
            summary="Whether the server is up, how busy, where its data live")
def health(settings: SettingsDep, store: StoreDep, runner: RunnerDep):
    return {"status": "ok", "time": time.time(),
            "jobs_running": len(runner.running) if runner else 0,
            "data_dir": str(store.root),
            "executor": (f"dask {settings.dask_scheduler}" if settings.dask_scheduler
                         else "local worker processes"),
            "auth": bool(settings.api_token)}
