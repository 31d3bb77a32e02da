"""The result documents of the job kinds, as response models (for the OpenAPI and its
generated clients): what ``GET /api/jobs/{id}`` answers in ``result`` once a job
succeeded (a simulate job's is :class:`server.schemas.SimulateResult`).

Each document is what the model writes (:mod:`server.bridge` runs it): the top-level fields
are typed here, the nested tables less strictly (their columns are the configuration's
channels and parameters). A field a newer model adds passes through (``extra="allow"``);
non-finite numbers are null (JSON has no NaN).
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["ParamSetDoc", "IdentifyResult", "IdentifyBatchResult", "SweepResult",
           "GapResult", "PowerResult"]

#: a number, or null where the model's value is not finite
Num = float | None


class _Doc(BaseModel):
    model_config = ConfigDict(extra="allow")


class ParamSetDoc(_Doc):
    """A parameter set (``model.core.params.ParamSet.to_dict``)."""
    config: str
    values: dict[str, Num] = Field(description="name -> value, SI units")
    units: dict[str, str] = Field(default_factory=dict)
    bounds: dict[str, list[Num]] = Field(default_factory=dict,
                                         description="name -> [lower, upper], null unbounded")
    spring: dict[str, Any] = Field(default_factory=dict)
    effects: list[Any] = Field(default_factory=list)
    terms: list[Any] = Field(default_factory=list)


class IdentifyResult(_Doc):
    """One identification (``model.reports.identify.result_document``)."""
    config: str
    estimates: dict[str, Num] = Field(description="parameter -> estimate, SI units")
    params: ParamSetDoc = Field(description="the identified parameter set")
    table: list[dict[str, Any]] = Field(description="one row per parameter: initial, bounds, "
                                        "estimate, stderr, ci95, free, identifiable")
    combinations: Any = Field(None, description="parameter combinations the data determine "
                              "where the parameters alone are not")
    free: list[str]
    correlation: dict[str, Any] = Field(description="names and matrix of the free parameters")
    fit: dict[str, list[dict[str, Any]]] = Field(
        description="fit % per trial (train, validation), per variant and channel")
    rmse: dict[str, list[dict[str, Any]]]
    fit_average_train: dict[str, Any]
    score_policy: str | None = None
    warnings: list[Any]
    method: str
    stages: list[dict[str, Any]]
    iterations: int
    simulations: int
    elapsed_s: Num


class IdentifyBatchResult(_Doc):
    """A batch identification (``train_sets``): one result per set, in order."""
    batch: list[IdentifyResult]


class SweepResult(_Doc):
    """A linear-validity sweep (``model.analysis.sweep``): grids indexed
    ``[amplitude][frequency]``, per measured channel."""
    config: str
    input: str
    amplitudes: list[float] = Field(description="N m")
    frequencies: list[float] = Field(description="Hz")
    units: dict[str, str]
    rmse: dict[str, list[list[Num]]]
    fit: dict[str, list[list[Num]]]
    thd: dict[str, list[list[Num]]]
    steady: list[list[bool]]
    settle_time_s: list[list[Num]]
    flags: list[Any]
    elapsed_s: Num
    info: dict[str, Any]


class SplitPart(_Doc):
    """One validation trial's two parts, seconds each (report 0: too short to cut)."""
    trial: str
    selection_s: Num
    report_s: Num


class GapSplit(_Doc):
    """How the validation trials were cut in time: the first part of each decides
    everything, the last (``report_share`` of it) only reports."""
    report_share: float
    parts: list[SplitPart]
    rule: str
    has_report_part: bool


class HeldOutModel(_Doc):
    """A nested model on the report parts: the first effect, the first two, ..."""
    model: str = Field(description="its effects, effect@location joined by '+'")
    closure_pct: Num
    closure_interval_pct: list[Num] = Field(description="[low, high] at the entry's level")
    share_pct: Num = Field(description="what its last effect adds to the closure of the "
                           "model before it")
    residual_to_floor: Num


class HeldOut(_Doc):
    """The closure on the report parts, which no decision touched, with paired
    block-bootstrap intervals at ``level``; ``closure_pct`` and its interval are the
    chosen model's (the last of ``models``), absent when no effect was chosen."""
    part: str
    seconds: Num
    blocks: int
    block_s: Num
    level: Num
    baseline_residual_to_floor: Num
    baseline_residual_to_floor_interval: list[Num]
    models: list[HeldOutModel]
    method: str
    floor_methods: list[str]
    closure_pct: Num = None
    closure_interval_pct: list[Num] | None = None


class HeldOutError(_Doc):
    """No held-out figure: a model diverged on the report part."""
    error: str


class GapResult(_Doc):
    """A sim-to-real gap diagnosis (``model.gap.diagnosis``)."""
    config: str
    baseline: dict[str, Any] = Field(description="the baseline's fit and its parameters")
    augmented: ParamSetDoc | None = Field(description="the parameters with the accepted "
                                          "effects, or null when none was accepted")
    where: dict[str, Any] = Field(description="where the model misses: channels, bands, "
                                  "regimes, time windows, against the noise floor")
    candidates: list[dict[str, Any]]
    verdict: dict[str, Any]
    shrink: dict[str, Any] = Field(description="validation fit before, after and at the "
                                   "ceiling, and the share of the gap closed")
    decision: dict[str, Any] = Field(description="the rules used")
    trail: list[Any]
    timings: dict[str, float]
    split: GapSplit | None = Field(None, description="the validation trials' selection "
                                   "and report parts")
    held_out: HeldOut | HeldOutError | None = Field(
        None, description="the closure on the report parts, with its interval; null without "
                          "a report part")


class PowerResult(_Doc):
    """An absorbed-power map (``model.analysis.power``): ``power_w[i][j]`` at
    ``dampings[i]``, ``frequencies[j]``."""
    config: str
    amplitude: float = Field(description="N m")
    dampings: list[float] = Field(description="N m s/rad")
    frequencies: list[float] = Field(description="Hz")
    power_w: list[list[Num]]
    linear_power_w: list[list[Num]] | None = None
    best_damping: list[Num]
    best_power_w: list[Num]
    units: dict[str, str]

