"""The API's request and response bodies (pydantic), one place for every route.

Requests are checked for shape here (types, ranges, lengths); the model checks meaning
(parameter bounds, grids, effect names) through :mod:`server.bridge`. Responses name the
fields of the records the store keeps; extra fields a newer store adds pass through.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import (AllowInfNan, BaseModel, ConfigDict, Field, FiniteFloat, Strict,
                      StringConstraints)

from model.core.configs import CONFIGS, VARIANTS

from .results import GapResult, IdentifyBatchResult, IdentifyResult, PowerResult, SweepResult

__all__ = [
    "Config", "Variant", "Grid", "Name", "Id", "ParamValues", "Signal", "ErrorBody",
    "ErrorItem", "JobStatus", "JobKind", "IdentifyJob", "SweepJob", "GapJob", "PowerJob",
    "SimulateJob",
    "SimulateRequest", "IdentifyRequest", "SweepRequest", "GapRequest", "PowerRequest",
    "SceneRequest", "ControlRequest",
    "Health", "ConfigsInfo", "TrialPublic", "TrialPage", "TrialData", "JobPublic",
    "JobQueued", "JobPage", "JobWithResult", "View3DInfo", "SceneShown", "ControlState",
    "ParamsInfo", "ModesInfo", "FrequencyResponse", "SimulateResult",
]

Config = Literal["swing", "pendulum", "system"]
Variant = Literal["nonlinear", "linear"]
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
JobKind = Literal["identify", "sweep", "gap", "power", "simulate"]
# written out for the type checker; kept in step with the model's constants
assert get_args(Config) == tuple(CONFIGS) and get_args(Variant) == tuple(VARIANTS)
#: a parameter, channel or effect name
Name = Annotated[str, StringConstraints(min_length=1, max_length=64)]
#: a record id (trial or job)
Id = Annotated[str, StringConstraints(min_length=1, max_length=64)]
#: parameter name -> value (a finite number, not a bool or a string; the model checks names
#: and bounds)
ParamValues = Annotated[dict[Name, Annotated[float, Strict(), AllowInfNan(False)]],
                        Field(max_length=64)]
#: trial ids of one role
Ids = Annotated[list[Id], Field(max_length=64)]
#: parameter name -> [lower, upper] instead of the paper's bounds (finite numbers; the model
#: refuses lower >= upper and a bound beyond physical sense, naming the parameter)
ParamBounds = Annotated[dict[Name, Annotated[
    list[Annotated[float, Strict(), AllowInfNan(False)]], Field(min_length=2, max_length=2)]],
    Field(max_length=64)]
_BOUNDS = ("parameter name -> [lower, upper] (SI units) instead of the paper's bounds, e.g. "
           "{\"m_2\": [0.5, 30]}: the values are checked against them and an identification "
           "searches within them; lower must be below upper and a mass, inertia, length or "
           "stiffness > 0, a friction >= 0")


def one_of(*pairs: tuple[str, str], not_both: tuple[tuple[str, str], ...] = ()) -> dict:
    """JSON Schema saying: of each pair of properties in ``pairs`` exactly one is given, and
    of each pair in ``not_both`` at most one. Said without a top-level ``oneOf`` (which
    client generators, openapi-python-client among them, turn into an untyped body):
    ``dependentSchemas`` for "not both", ``not: {not: {anyOf}}`` for "at least one"."""
    dependent: dict[str, dict] = {}
    for a, b in (*pairs, *not_both):
        dependent[a] = {"not": {"required": [b]}}
    at_least = [{"anyOf": [{"required": [a]}, {"required": [b]}]} for a, b in pairs]
    out: dict = {"dependentSchemas": dependent}
    if at_least:
        out["not"] = {"not": at_least[0] if len(at_least) == 1 else {"allOf": at_least}}
    return out


class Request(BaseModel):
    """A request body: strict types (no false for 0, no "1" for 1), as the schema says, and
    no field it does not know (a misspelt "validation" is refused, not ignored)."""
    model_config = ConfigDict(strict=True, extra="forbid")


class GridRange(Request):
    """numpy.linspace(lo, hi, n)"""
    model_config = ConfigDict(extra="forbid", strict=True)
    lo: FiniteFloat
    hi: FiniteFloat
    n: int = Field(ge=1, le=10_000)


#: a list of numbers, or {"lo", "hi", "n"} for numpy.linspace(lo, hi, n)
Grid = Annotated[list[FiniteFloat], Field(min_length=1, max_length=10_000)] | GridRange


class ErrorItem(BaseModel):
    """One thing wrong with a request."""
    loc: list[str | int] = Field(description="where: the part (body, query, path) then the "
                                 "field names and list indices, e.g. [\"body\", \"free\", 0]; "
                                 "empty when the model cannot say")
    type: str = Field(description="the rule broken, e.g. missing, int_type, "
                      "unknown_parameter, not_found, json_invalid")
    msg: str


class ErrorBody(BaseModel):
    """Every 4xx answer: what is wrong, naming the field, row or column."""
    detail: str = Field(description="what is wrong, in words, naming each field")
    errors: list[ErrorItem] = Field(default_factory=list, description="each error of a "
                                    "refused request (422, 400), one per field")


class Signal(Request):
    """A test signal on one input: a sine, the paper's pink multisine, or band noise."""
    model_config = ConfigDict(extra="forbid", strict=True)
    kind: Literal["sine", "multisine", "noise"]
    duration: float = Field(60.0, gt=0, le=3600, description="s")
    rate: float = Field(1000.0, ge=1, le=10_000, description="Hz")
    input: Literal["tau_swing", "tau_gen"] | None = Field(
        None, description="the driven input (default: the configuration's first)")
    amplitude: float = Field(1.0, ge=0, le=1000, description="N m (sine)")
    frequency: float = Field(0.5, gt=0, le=100, description="Hz (sine)")
    rms: float | None = Field(None, ge=0, le=1000, description="N m (multisine: 2, "
                              "noise: 0.4 when not given)")
    seed: int = Field(1, ge=0, le=2**31 - 1)


# ---- requests ---------------------------------------------------------------------------
class SimulateRequest(Request):
    """A stored trial (``trial_id``) or a test signal (``signal``): exactly one of them."""
    model_config = ConfigDict(strict=True, extra="forbid",
                              json_schema_extra=one_of(("trial_id", "signal")))
    config: Config
    variant: Variant = "nonlinear"
    params: ParamValues | None = None
    bounds: ParamBounds | None = Field(None, description=_BOUNDS)
    # not nullable: give the one that applies (the schema's one_of)
    trial_id: Id = None  # type: ignore[assignment]
    signal: Signal = None  # type: ignore[assignment]
    decimate: int | None = Field(None, ge=1, le=100_000)
    effects: EffectSpecs | None = Field(
        None, description="catalogue effects in the simulated model, as the gap diagnosis "
                          "writes them, e.g. quadratic_drag:pendulum:c_q=0.08")


class IdentifyRequest(Request):
    """``train`` (one identification) or ``train_sets`` (a batch): exactly one of them;
    ``free`` or ``fixed`` (or neither: all but the rig constants, the tool holding what the
    data cannot separate), not both."""
    config: Config
    # not nullable: give the one that applies (the schema's one_of)
    train: Annotated[Ids, Field(min_length=1)] = Field(
        None, description="the training trials' ids")  # type: ignore[arg-type]
    train_sets: list[Annotated[Ids, Field(min_length=1)]] = Field(
        None, min_length=1, max_length=64,  # type: ignore[arg-type]
        description="a batch: one identification per set of trial ids (instead of train)")
    validate_: Ids = Field(default_factory=list, alias="validate")
    free: Annotated[list[Name], Field(min_length=1, max_length=64)] = Field(
        None,  # type: ignore[arg-type]
        description="the parameters to estimate (the configuration's estimable ones)")
    fixed: Annotated[list[Name], Field(max_length=64)] = Field(
        None, description="the parameters to hold (the others are estimated)")  # type: ignore[arg-type]
    params: ParamValues | None = Field(None, description="the start (the paper's initial "
                                       "values where not given)")
    bounds: ParamBounds | None = Field(None, description=_BOUNDS)

    model_config = ConfigDict(populate_by_name=True, strict=True, extra="forbid",
                              json_schema_extra=one_of(("train", "train_sets"),
                                                       not_both=(("free", "fixed"),)))


class SweepRequest(Request):
    config: Config
    input: Literal["tau_swing", "tau_gen"] | None = None
    amplitudes: Grid
    frequencies: Grid
    params: ParamValues | None = None
    bounds: ParamBounds | None = Field(None, description=_BOUNDS)


class GapRequest(Request):
    config: Config
    train: Ids = Field(min_length=1)
    validate_: Ids = Field(min_length=1, alias="validate")
    params: ParamValues | None = None
    bounds: ParamBounds | None = Field(None, description=_BOUNDS + "; without params, the "
                                       "baseline is identified within them")
    effects: EffectSpecs | None = Field(
        None, description="effect specs, e.g. quadratic_drag:pendulum or "
                          "quadratic_drag:pendulum:c_q=0.08")
    #: discovery beyond the catalogue: auto (when no catalogue effect closes two thirds of
    #: a significant gap), always, never
    discover: Literal["auto", "always", "never"] = "auto"

    model_config = ConfigDict(populate_by_name=True, strict=True, extra="forbid")


class PowerRequest(Request):
    config: Literal["system"] = "system"
    dampings: Grid
    frequencies: Grid
    amplitude: float = Field(2.0, gt=0, le=200)
    params: ParamValues | None = None
    bounds: ParamBounds | None = Field(None, description=_BOUNDS)


#: a trajectory channel: channel name -> samples
#: effect specs NAME:LOCATION[:param=value,...]
EffectSpecs = Annotated[list[Annotated[str, StringConstraints(min_length=1, max_length=200)]],
                        Field(max_length=32)]
Series = Annotated[dict[Name, Annotated[list[FiniteFloat], Field(max_length=200_000)]],
                   Field(max_length=16)]


class SceneRequest(Request):
    config: Config
    t: list[FiniteFloat] = Field(min_length=1, max_length=200_000, description="s")
    simulated: Series | None = Field(None, description="theta_swing, theta_rel (rad)")
    measured: Series | None = Field(None, description="the measured angles (rad): the ghost")
    inputs: Series | None = Field(None, description="tau_swing, tau_gen (N m): the drive "
                                                    "and the generator are coloured by them")
    floor: dict[Literal["theta_swing", "theta_rel"],
                Annotated[float, Field(ge=0, le=10)]] | None = Field(
        None, description="each angle's noise-floor standard deviation (rad): the ghost is "
                          "highlighted where it parts from the model by more than 3 of them")
    params: ParamValues | None = None
    title: str | None = Field(None, max_length=200)


class ControlRequest(Request):
    action: Literal["play", "pause"] | None = None
    time: FiniteFloat | None = Field(None, ge=0, le=1e6, description="s")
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
    parts: list[str] | None = Field(None, description="an upload split at its empty cells "
                                    "(split_gaps): every part's id, this one first")


class JobPublic(_Public):
    id: str
    kind: JobKind
    status: JobStatus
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


class JobQueued(JobPublic):
    """A job just queued (202; ``Location`` names it)."""
    detail: str | None = Field(None, description="why the request became a job")


_RESULT = "the job's result document once it succeeded, else null"


class IdentifyJob(JobPublic):
    """An identify job; its result is one identification, or a batch's (``train_sets``)."""
    kind: Literal["identify"]
    result: IdentifyResult | IdentifyBatchResult | None = Field(None, description=_RESULT)


class SweepJob(JobPublic):
    kind: Literal["sweep"]
    result: SweepResult | None = Field(None, description=_RESULT)


class GapJob(JobPublic):
    kind: Literal["gap"]
    result: GapResult | None = Field(None, description=_RESULT)


class PowerJob(JobPublic):
    kind: Literal["power"]
    result: PowerResult | None = Field(None, description=_RESULT)


class SimulateJob(JobPublic):
    """A simulation too long for the request; its result is what a short one answers."""
    kind: Literal["simulate"]
    result: SimulateResult | None = Field(None, description=_RESULT)


#: a job with its result, the result's model chosen by the job's ``kind``
JobWithResult = Annotated[IdentifyJob | SweepJob | GapJob | PowerJob | SimulateJob,
                          Field(discriminator="kind")]


class Page(BaseModel):
    total: int = Field(description="how many records match, on every page")
    limit: int | None
    offset: int


class JobPage(Page):
    items: list[JobPublic]


class TrialPage(Page):
    items: list[TrialPublic]


class TrialData(BaseModel):
    id: str
    decimate: int = Field(description="every decimate-th sample")
    t: list[float] = Field(description="s")
    columns: dict[str, list[float]] = Field(description="role -> samples, SI units")


class ParamInfo(BaseModel):
    name: str
    default: float
    initial: float | None
    lower: float | None
    upper: float | None
    unit: str
    description: str
    constant: bool
    estimable: bool


class ParamsInfo(BaseModel):
    config: str
    parameters: list[ParamInfo]


class Mode(_Public):
    natural_frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float
    eigenvalue: list[float] = Field(description="[real, imaginary] (1/s)")
    oscillatory: bool
    stable: bool


class ModesInfo(BaseModel):
    config: str
    modes: list[Mode]
    equilibrium: dict[str, float]


class FrequencyResponse(BaseModel):
    config: str
    frequency_hz: list[float]
    inputs: list[str]
    outputs: list[str]
    magnitude: list[list[list[float]]] = Field(description="[frequency][output][input], SI per N m")
    phase_deg: list[list[list[float]]] = Field(description="[frequency][output][input]")
    modes: list[Mode]


class SimulateResult(_Public):
    config: str
    variant: str
    samples: int
    decimate: int
    trajectory: dict[str, list[float | None]] = Field(description="t and each measured channel")
    x0_policy: str | None
    diverged: bool
    scores: dict[str, Any] | None = None
    measured: dict[str, list[float | None]] | None = None
    inputs: dict[str, list[float | None]] | None = Field(
        None, description="the inputs simulated (N m), decimated as the trajectory")
    noise_sd: dict[str, float | None] | None = Field(
        None, description="for a trial: each measured channel's white sensor noise, "
                          "standard deviation in SI units (None when sampled under 100 Hz)")


class View3DInfo(_Public):
    enabled: bool
    url: str | None = Field(description="the 3D view's page on this server's own port "
                            "(``/view3d/``; its websocket is ``/view3d``)")
    direct_url: str | None = Field(None, description="viser's own address (a second port)")
    port: int | None = Field(description="viser's own port")


class SceneShown(BaseModel):
    ok: bool
    frames: int


class ControlState(BaseModel):
    playing: bool
    time: float = Field(description="the view's time, s")
    speed: float
    t_start: float = Field(description="the trajectory's first time, s")
    t_end: float = Field(description="its last time, s")
    frames: int = Field(description="its samples")
