"""The API's request and response bodies (pydantic), one place for every route.

Requests are checked for shape here (types, ranges, lengths); the model checks meaning
(parameter bounds, grids, effect names) through :mod:`server.bridge`. Responses name the
fields of the records the store keeps; extra fields a newer store adds pass through.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from model.core.configs import CONFIGS, VARIANTS

__all__ = [
    "Config", "Variant", "Grid",
    "SimulateRequest", "IdentifyRequest", "SweepRequest", "GapRequest", "PowerRequest",
    "SceneRequest", "ControlRequest",
    "Health", "ConfigsInfo", "TrialPublic", "JobPublic", "JobWithResult", "View3DInfo",
    "SceneShown",
]

Config = Literal[CONFIGS]
Variant = Literal[VARIANTS]
#: a list of numbers, or {"lo", "hi", "n"} for numpy.linspace(lo, hi, n)
Grid = list[float] | dict[str, float]


# ---- requests ---------------------------------------------------------------------------
class SimulateRequest(BaseModel):
    config: Config
    variant: Variant = "nonlinear"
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
    #: discovery beyond the catalogue: auto (when no catalogue effect closes two thirds of
    #: a significant gap), always, never
    discover: Literal["auto", "always", "never"] = "auto"

    model_config = {"populate_by_name": True}


class PowerRequest(BaseModel):
    config: Literal["system"] = "system"
    dampings: Grid
    frequencies: Grid
    amplitude: float = Field(2.0, gt=0, le=200)
    params: dict[str, float] | None = None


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


# ---- responses --------------------------------------------------------------------------
class _Public(BaseModel):
    model_config = ConfigDict(extra="allow")


class Health(_Public):
    status: str
    time: float = Field(description="server clock, s since the epoch")
    jobs_running: int
    data_dir: str
    executor: str
    auth: bool = Field(description="whether /api calls need the API token")


class ChannelInfo(BaseModel):
    label: str
    unit: str


class ConfigInfo(BaseModel):
    inputs: list[str]
    measured: list[str]


class ConfigsInfo(BaseModel):
    configs: dict[str, ConfigInfo]
    variants: list[str]
    channels: dict[str, ChannelInfo]
    inputs: dict[str, ChannelInfo]
    units: dict[str, list[str]]


class TrialPublic(_Public):
    id: str
    name: str
    config: str
    n: int
    rate_hz: float
    duration_s: float
    columns: list[str]
    metadata: dict[str, Any]
    warnings: list[str]
    sha256: str
    created: float


class JobPublic(_Public):
    id: str
    kind: str
    status: str
    progress: float = Field(description="0 to 1")
    message: str
    request: dict[str, Any]
    error: str | None
    created: float
    started: float | None
    finished: float | None
    cancel: bool
    resubmitted_from: str | None
    elapsed_s: float | None = Field(description="s from start to finish (or to now)")


class JobWithResult(JobPublic):
    result: Any = None


class View3DInfo(_Public):
    enabled: bool
    url: str | None
    port: int | None


class SceneShown(BaseModel):
    ok: bool
    frames: int
