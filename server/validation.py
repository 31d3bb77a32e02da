"""Checks a job request passes before it is queued, so a bad one fails now with a 4xx
naming the field instead of later as a failed job.

Everything the worker would refuse without running the model is checked here: trial ids
(stored, of the request's configuration, with the channels the job needs), parameter names
and values (``model.default_params(config)`` knows each configuration's), ``free`` and
``fixed``, grids, effects and signals. Each refusal is a :class:`~server.errors.Refused`
whose ``loc`` points at the field, as a schema's validation error does.
"""

from __future__ import annotations

from collections.abc import Sequence

from fastapi import HTTPException

from model.core import configs
from model.core.errors import IpwecError, ParameterError

from . import bridge
from .errors import Refused
from .settings import Settings
from .store import NotFound, Store

__all__ = ["check_queue", "check_trials", "check_grid", "grid_size", "check_params",
           "check_free_fixed", "check_effects", "check_identify", "check_gap",
           "check_simulate", "check_input"]

Loc = tuple[str | int, ...]


def check_queue(store: Store, settings: Settings) -> None:
    """429 when ``settings.max_queue`` jobs are already queued."""
    if store.count_jobs(("queued",)) >= settings.max_queue:
        raise HTTPException(429, f"the job queue is full ({settings.max_queue} queued); "
                                 "try again when some have run")


def _loc(field: str | Loc) -> Loc:
    """``"train"`` -> ``("body", "train")``; a tuple is taken as it is."""
    return ("body", field) if isinstance(field, str) else field


def check_trials(store: Store, config: str, ids, field: str | Loc,
                 needs: Sequence[str] = ()) -> None:
    """404 for an id the store does not hold, 422 for a trial of another configuration or
    without one of the channels ``needs``."""
    loc = _loc(field)
    for k, i in enumerate(ids):
        try:
            rec = store.trial(i)
        except NotFound:
            raise Refused(404, (*loc, k), f"no trial with id {i}", "not_found") from None
        if rec["config"] != config:
            raise Refused(422, (*loc, k), f"trial {i} is a {rec['config']} trial, not "
                                          f"{config}", "wrong_config")
        missing = [c for c in needs if c not in rec["columns"]]
        if missing:
            raise Refused(422, (*loc, k), f"trial {i} has no {missing[0]} column; it is "
                                          "needed here", "missing_channel")


def check_params(config: str, values: dict | None, *, initial: bool = False,
                 field: str | Loc = "params", bounds: dict | None = None):
    """The parameter set ``values`` make (on the defaults, or the paper's initial values)
    within ``bounds`` (the request's, else the paper's); 422 naming the parameter for a
    name ``config`` does not have, a value out of its bounds or a bound beyond physical
    sense."""
    loc = _loc(field)
    known = [s.name for s in bridge.param_specs(config)]
    for name in values or {}:
        if name not in known:
            raise Refused(422, (*loc, name), f"unknown parameter {name!r} for {config}; "
                          f"known: {', '.join(known)}", "unknown_parameter")
    try:
        return bridge.make_params(config, values, initial=initial, bounds=bounds)
    except ParameterError as exc:
        where = ((*loc, str(exc.name)) if exc.name in (values or {}) else
                 ("body", "bounds", str(exc.name)) if exc.name in (bounds or {}) else loc)
        raise Refused(422, where, str(exc), "parameter_error") from None


def check_free_fixed(config: str, free: list[str] | None, fixed: list[str] | None) -> None:
    """``free`` names estimable parameters of ``config``, ``fixed`` known ones, not both
    given, and something is left to estimate."""
    estimable = list(bridge.default_params(config).names)
    known = {s.name for s in bridge.param_specs(config)}
    if free is not None and fixed is not None:
        both = [n for n in free if n in set(fixed)]
        raise Refused(422, ("body", "fixed"), "give free or fixed, not both" + (
            f" ({both[0]} is in both)" if both else ""), "free_and_fixed")
    for k, name in enumerate(free or []):
        if name not in estimable:
            raise Refused(422, ("body", "free", k), f"unknown free parameter {name!r}; "
                          f"estimable in {config}: {', '.join(estimable)}", "unknown_parameter")
    for k, name in enumerate(fixed or []):
        if name not in known:
            raise Refused(422, ("body", "fixed", k), f"unknown parameter {name!r} for "
                          f"{config}", "unknown_parameter")
    if free is not None and not free:
        raise Refused(422, ("body", "free"), "no parameter is free", "too_short")
    if fixed is not None and set(estimable) <= set(fixed):
        raise Refused(422, ("body", "fixed"), "every parameter is fixed: none is left to "
                      "estimate", "no_free_parameter")


def check_effects(config: str, effects: list[str] | None) -> None:
    """Each effect name is in the gap diagnosis' catalogue for ``config``."""
    for k, name in enumerate(effects or []):
        try:
            bridge.check_effects(config, [name])
        except IpwecError as exc:
            raise Refused(422, ("body", "effects", k), str(exc), "unknown_effect") from None


def check_input(config: str, role: str | None, field: str | Loc = "input") -> None:
    """``role`` (when given) is one of the inputs that drive ``config``."""
    if role is not None and role not in configs.INPUTS[config]:
        raise Refused(422, _loc(field), f"{role!r} does not drive {config!r}; its inputs: "
                      f"{', '.join(configs.INPUTS[config])}", "wrong_input")


def _thetas(config: str) -> list[str]:
    """The angle channels an identification fits (each training trial must have them)."""
    return [c for c in configs.MEASURED[config] if c.startswith("theta")]


def check_identify(store: Store, req) -> None:
    """Everything of an identify request the worker would refuse."""
    if (req.train is None) == (req.train_sets is None):
        raise Refused(422, ("body", "train"), "give the training trial ids in train, or a "
                      "batch in train_sets (not both)", "train_xor_train_sets")
    needs = _thetas(req.config)
    if req.train is not None:
        check_trials(store, req.config, req.train, "train", needs)
    for k, ids in enumerate(req.train_sets or []):
        check_trials(store, req.config, ids, ("body", "train_sets", k), needs)
    check_trials(store, req.config, req.validate_, "validate")
    check_free_fixed(req.config, req.free, req.fixed)
    check_params(req.config, req.params, initial=True, bounds=req.bounds)


def check_gap(store: Store, req) -> None:
    """Everything of a gap request the worker would refuse."""
    check_trials(store, req.config, req.train, "train", _thetas(req.config))
    check_trials(store, req.config, req.validate_, "validate")
    if req.params or req.bounds:
        check_params(req.config, req.params, bounds=req.bounds, initial=not req.params)
    check_effects(req.config, req.effects)


def check_simulate(store: Store, req) -> float:
    """A simulate request's trial or signal, parameters and effects; the samples it
    simulates (the trial's, or duration x rate)."""
    if (req.trial_id is None) == (req.signal is None):
        raise Refused(422, ("body", "trial_id"), "give either trial_id or signal",
                      "trial_id_xor_signal")
    params = check_params(req.config, req.params, bounds=req.bounds)
    for k, spec in enumerate(req.effects or []):
        try:
            bridge.with_effects(req.config, params, [spec])
        except IpwecError as exc:
            raise Refused(422, ("body", "effects", k), str(exc), "unknown_effect") from None
    if req.effects:
        try:
            bridge.with_effects(req.config, params, req.effects)
        except IpwecError as exc:  # each is known, together they are not (one twice)
            raise Refused(422, ("body", "effects"), str(exc), "value_error") from None
    if req.trial_id is not None:
        check_trials(store, req.config, [req.trial_id], ("body", "trial_id"))
        return store.trial(req.trial_id)["n"]
    assert req.signal is not None
    check_input(req.config, req.signal.input, ("body", "signal", "input"))
    bridge.check_signal(req.config, req.signal.model_dump())
    return req.signal.duration * req.signal.rate


def grid_size(spec) -> int:
    """Points of a grid spec (a list, or {lo, hi, n}); 0 when ``n`` is not a number."""
    if isinstance(spec, dict):
        try:
            return int(spec.get("n", 0))
        except (TypeError, ValueError):
            return 0
    return len(spec)


def check_grid(req, rows: str, cols: str, settings: Settings) -> None:
    """A grid job's size (at most ``settings.max_grid_points``), grids and parameters."""
    a, b = (g.model_dump() if hasattr(g, "model_dump") else g
            for g in (getattr(req, rows), getattr(req, cols)))
    n_rows, n_cols = grid_size(a), grid_size(b)
    if n_rows * n_cols > settings.max_grid_points:
        raise Refused(422, ("body", rows), f"{n_rows} x {n_cols} points ({rows} x {cols}), "
                      f"more than the {settings.max_grid_points} allowed", "too_large")
    for name, spec in ((rows, a), (cols, b)):
        try:
            bridge.grid(spec, name)
        except IpwecError as exc:
            raise Refused(422, ("body", name), str(exc).removeprefix(f"{name}: "),
                          "value_error") from None
    check_params(req.config, req.params, bounds=req.bounds)
