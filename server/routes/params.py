"""The model's constants and parameters: configurations, parameter tables, modes and
frequency responses (computed in the request: they take milliseconds)."""

from __future__ import annotations

from fastapi import APIRouter, Query

from .. import bridge
from ..errors import responses
from ..schemas import Config, ConfigsInfo, FrequencyResponse, ModesInfo, ParamsInfo, ParamValues

router = APIRouter(prefix="/api", tags=["model"])


@router.get("/configs", response_model=ConfigsInfo, responses=responses(),
            summary="Configurations, variants, channels and units")
def configs():
    """Configurations (inputs, measured channels), variants, channel and input labels."""
    return bridge.configs_info()


@router.get("/params/{config}", response_model=ParamsInfo, responses=responses(422),
            summary="A configuration's parameter table")
def params(config: Config):
    return bridge.params_info(config)


@router.get("/modes/{config}", response_model=ModesInfo, responses=responses(422),
            summary="Linear modes and equilibrium at the default parameters")
def modes(config: Config):
    return bridge.modes(config, None)


@router.post("/modes/{config}", response_model=ModesInfo, responses=responses(422),
             summary="Linear modes and equilibrium at these parameters")
def modes_for(config: Config, values: ParamValues):
    return bridge.modes(config, values)


@router.get("/frequency-response/{config}", response_model=FrequencyResponse,
            responses=responses(422), summary="Bode data of the linear model")
def frequency_response(config: Config, fmin: float = Query(0.05, gt=0, le=100),
                       fmax: float = Query(3.0, gt=0, le=100),
                       n: int = Query(300, ge=2, le=5000)):
    """Magnitude and phase on ``n`` log-spaced frequencies from ``fmin`` to ``fmax``
    (Hz, fmin < fmax)."""
    return bridge.frequency_response(config, None, fmin, fmax, n)
