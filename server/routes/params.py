"""The model's constants and parameters: configurations, parameter tables, modes and
frequency responses (computed in the request: they take milliseconds)."""

from __future__ import annotations

from fastapi import APIRouter, Query

from .. import bridge
from ..schemas import Config, ConfigsInfo

router = APIRouter(prefix="/api", tags=["model"])


@router.get("/configs", response_model=ConfigsInfo)
def configs():
    """Configurations (inputs, measured channels), variants, channel and input labels."""
    return bridge.configs_info()


@router.get("/params/{config}")
def params(config: Config):
    return bridge.params_info(config)


@router.get("/modes/{config}")
def modes(config: Config):
    return bridge.modes(config, None)


@router.post("/modes/{config}")
def modes_for(config: Config, values: dict[str, float]):
    return bridge.modes(config, values)


@router.get("/frequency-response/{config}")
def frequency_response(config: Config, fmin: float = Query(0.05, gt=0),
                       fmax: float = Query(3.0, gt=0), n: int = Query(300, ge=2, le=5000)):
    return bridge.frequency_response(config, None, fmin, fmax, n)
