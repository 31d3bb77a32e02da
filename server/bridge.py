"""The one thin layer between the server and the model package.

Everything the API or a worker asks of ``model`` goes through these functions: they turn
plain request dicts (already shape-checked by the API's schemas) into model calls and the
answers into JSON-ready dicts. Model errors (``model.core.errors.IpwecError``) pass through
unchanged; the API turns them into 4xx answers naming the field.
"""

from __future__ import annotations

import json
import math

import numpy as np

import model
from model.core import configs
from model.core.errors import ConfigError, ParameterError
from model.core.params import ParamSet, default_params, param_specs
from model.data import trials
from model.data.grids import parse_grid

__all__ = ["configs_info", "params_info", "make_params", "grid", "read_trial", "check_effects",
           "sample_trials", "simulate", "modes", "frequency_response", "executor", "run_job",
           "with_effects", "check_signal",
           "JOB_KINDS"]

JOB_KINDS = ("identify", "sweep", "gap", "power")


def version() -> str:
    """ipwec's version (the API's and ``ipwec --version``'s)."""
    return model.__version__


def configs_info() -> dict:
    """The configurations, variants, output channels and inputs, for the dashboard."""
    c = configs
    return {"configs": {k: {"inputs": list(c.INPUTS[k]), "measured": list(c.MEASURED[k])}
                        for k in c.CONFIGS},
            "variants": list(c.VARIANTS),
            "channels": {ch: {"label": c.CHANNEL_LABELS[ch], "unit": c.CHANNEL_UNITS[ch]}
                         for ch in c.OUTPUTS},
            "inputs": {k: {"label": v, "unit": c.CHANNEL_UNITS[k]}
                       for k, v in c.INPUT_LABELS.items()},
            "units": column_units()}


def column_units() -> dict:
    """The unit suffixes a trial column may carry, by the SI unit of its quantity: the first
    spelling of each distinct factor (``Nm`` and ``N*m`` are read too, but not offered)."""
    out = {}
    for quantity, table in trials.UNITS.items():
        names, seen = [], set()
        for name, factor in table.items():
            if factor not in seen:
                seen.add(factor)
                names.append(name)
        out[trials.SI_UNIT[quantity]] = names
    return out


def params_info(config: str) -> dict:
    p = default_params(config)
    return {"config": config, "parameters": [
        {"name": s.name, "default": s.default, "initial": s.initial,
         "lower": None if not math.isfinite(s.lower) else s.lower,
         "upper": None if not math.isfinite(s.upper) else s.upper, "unit": s.unit,
         "description": s.description, "constant": s.constant, "estimable": s.name in p.names}
        for s in param_specs(config)]}


def make_params(config: str, values: dict | None, *, initial: bool = False,
                bounds: dict | None = None) -> ParamSet:
    """Defaults (or the paper's initial values) with ``values`` overriding, checked against
    the paper's bounds or, for the parameters it names, ``bounds`` ({name: [lo, hi]},
    :func:`model.core.params.check_bounds`: refused naming the parameter beyond physical
    sense), which the set then carries (an identification searches within them)."""
    from model.core.params import check_bounds

    configs.check_config(config)
    base = model.initial_params(config) if initial else default_params(config)
    if not values and not bounds:
        return base
    for k, v in (values or {}).items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"parameter {k!r} must be a finite number", k)
    return base.replace(bounds=check_bounds(config, bounds), **(values or {}))


def grid(spec, name: str) -> np.ndarray:
    """A list of numbers or {"lo", "hi", "n"} -> array; ConfigError naming ``name``."""
    return parse_grid(spec, name)


def read_trial(data: bytes, config: str, mapping: dict | None = None,
               split_gaps: bool = False, max_rows: int | None = None, *,
               sep: str | None = None, decimal: str | None = None,
               columns: str | None = None, filename: str | None = None) -> list:
    """An uploaded file's bytes as validated ``model.data.trials.Trial`` s: one, or with
    ``split_gaps`` one per stretch between empty (NaN) cells (TrialError naming the row or
    column otherwise, and the file by ``filename`` when given). ``sep``, ``decimal``: a
    CSV's separator and decimal mark; ``columns``: a MATLAB matrix's column names,
    comma-separated (None: from the file)."""
    from model.core.errors import TrialError
    from model.data.trials import read_trial_parts

    try:
        return read_trial_parts(data, config=config, mapping=mapping, split_gaps=split_gaps,
                                max_rows=max_rows, sep=sep, decimal=decimal, columns=columns)
    except TrialError as exc:
        if not filename or "<upload>" not in str(exc):
            raise
        raise type(exc)(str(exc).replace("<upload>", repr(filename)), exc.column,
                        exc.row) from None


def check_effects(config: str, effects: list[str]) -> None:
    """Refuse effect names the gap diagnosis does not know for ``config`` (ConfigError)."""
    from model.gap.pipeline.screen import candidate_list

    candidate_list(config, effects)


def sample_trials(config: str, seed: int, duration: float, effects: list[str]) -> dict:
    """The bench emulator's trials (name -> Trial) of ``config`` with hidden ``effects``
    (effect specs such as "quadratic_drag:pendulum:c_q=0.08"), ``duration`` s each."""
    from model.core.effects import parse_effect
    from model.data.bench import bench_trials

    truth = default_params(config).replace(effects=[parse_effect(e) for e in effects])
    return bench_trials(config, truth, seed=seed, duration=duration)


def arrow_stream(columns: dict, metadata: dict[str, str]) -> bytes:
    """float64 columns as one Arrow IPC stream (``metadata`` in the schema)."""
    import pyarrow as pa

    table = pa.table({k: np.asarray(v, float) for k, v in columns.items()})
    table = table.replace_schema_metadata({k: str(v) for k, v in metadata.items()})
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes()


def _finite(doc):
    """``doc`` with every non-finite float as None (a fit of a constant channel is NaN),
    so that it is valid JSON."""
    if isinstance(doc, dict):
        return {k: _finite(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [_finite(v) for v in doc]
    if isinstance(doc, float) and not math.isfinite(doc):
        return None
    return doc


def _listed(x) -> list:
    """A series for JSON: non-finite samples (a diverged run's) as None."""
    x = np.asarray(x, float)
    return [None if not math.isfinite(v) else v for v in x.tolist()] \
        if not np.isfinite(x).all() else x.tolist()


def _decimated(res, every: int, channels) -> dict:
    return {"t": res.t[::every].tolist(),
            **{ch: _listed(res.channel(ch)[::every]) for ch in channels}}


def _given(spec: dict, key: str, default: float) -> float:
    """``spec[key]`` as a float, ``default`` when it is missing or None."""
    value = spec.get(key)
    return default if value is None else float(value)


def check_signal(config: str, spec: dict) -> str:
    """The input a signal drives; ConfigError naming the field when the signal's duration,
    rate or input cannot be simulated in ``config``."""
    dur = float(spec.get("duration", 60.0))
    if not 0 < dur <= 3600:
        raise ConfigError("signal.duration must be in (0, 3600] s")
    rate = float(spec.get("rate", 1000.0))
    if not 1 <= rate <= 10_000:
        raise ConfigError("signal.rate must be in [1, 10000] Hz")
    if dur * rate < 2:
        raise ConfigError(f"signal.duration: {dur:g} s at signal.rate {rate:g} Hz is fewer "
                          "than 2 samples")
    role = spec.get("input") or configs.INPUTS[config][0]
    if role not in configs.INPUTS[config]:
        raise ConfigError(f"signal.input {role!r} does not drive {config!r}")
    return role


def _signal_inputs(config: str, spec: dict) -> tuple[float, dict]:
    kind = spec.get("kind")
    role = check_signal(config, spec)
    dur = float(spec.get("duration", 60.0))
    rate = float(spec.get("rate", 1000.0))
    if kind == "sine":
        amp, f = float(spec.get("amplitude", 1.0)), float(spec.get("frequency", 0.5))
        t, u = model.sine(amplitude=amp, frequency=f, duration=dur, rate=rate)
    elif kind == "multisine":
        t, u = model.pink_multisine(rms=_given(spec, "rms", 2.0), seed=int(spec.get(
            "seed", 1)), period=min(300.0, dur), periods=dur / min(300.0, dur), rate=rate)
    elif kind == "noise":
        t, u = model.filtered_noise(rms=_given(spec, "rms", 0.4),
                                    seed=int(spec.get("seed", 1)), duration=dur, rate=rate)
    else:
        raise ConfigError("signal.kind must be sine, multisine or noise")
    return float(t[1] - t[0]), {role: u}


def _simulated(request: dict, trial=None):
    """(config, variant, the result, scores or None, samples, the inputs by role) of a
    simulate request."""
    config = request["config"]
    variant = request.get("variant", "nonlinear")
    params = with_effects(config, make_params(config, request.get("params"),
                                              bounds=request.get("bounds")),
                          request.get("effects"))
    if trial is not None:
        res = model.simulate_trial(trial, config, params, variant=variant)
        inputs = {r: trial.get(r) for r in configs.INPUTS[config] if trial.has(r)}
        return config, variant, res, _finite(model.score(trial, res)), trial.n, inputs
    dt, inputs = _signal_inputs(config, request.get("signal") or {})
    res = model.simulate(config, params, dt=dt, variant=variant, **inputs)
    return config, variant, res, None, res.t.size, inputs


def with_effects(config: str, params, specs):
    """``params`` with the effects ``specs`` (NAME:LOCATION:param=value,...) in them."""
    if not specs:
        return params
    from model.core.effects import parse_effect

    return params.replace(effects=[parse_effect(s if s.count(":") == 2 else f"{s}:")
                                   for s in specs])


def simulate(request: dict, trial=None, *, arrow: bool = False) -> dict | bytes:
    """Simulate a stored trial (``trial``) or a signal; trajectories and, for a trial, scores
    (decimated to about 2500 points unless ``request["decimate"]`` says). ``arrow``: one
    Arrow IPC stream instead, columns t, each channel and, for a trial, ``measured_<channel>``;
    the rest (config, variant, samples, decimate, x0_policy, diverged, scores as JSON) in
    the schema's metadata."""
    config, variant, res, scores, n, inputs = _simulated(request, trial)
    chans = model.MEASURED[config]
    every = max(1, int(request.get("decimate") or math.ceil(n / 2500)))
    head = {"config": config, "variant": variant, "samples": n, "decimate": every,
            "x0_policy": res.info.get("x0_policy"),
            "diverged": bool(res.info.get("diverged", False))}
    if trial is not None:
        head["noise_sd"] = _noise_sd(trial, chans)
    measured = ({ch: trial.get(ch)[::every] for ch in chans if trial.has(ch)}
                if trial is not None else {})
    if arrow:
        cols = {"t": res.t[::every], **{ch: res.channel(ch)[::every] for ch in chans},
                **{f"measured_{ch}": v for ch, v in measured.items()}}
        meta = {k: json.dumps(v) if not isinstance(v, str) else v
                for k, v in {**head, "scores": scores}.items()}
        return arrow_stream(cols, meta)
    out = {**head, "trajectory": _decimated(res, every, chans),
           "inputs": {r: _listed(np.asarray(u, float)[::every]) for r, u in inputs.items()}}
    if trial is not None:
        out["scores"] = scores
        out["measured"] = {"t": trial.t[::every].tolist(),
                           **{ch: _listed(v) for ch, v in measured.items()}}
    return out


def _noise_sd(trial, chans) -> dict:
    """Each measured channel's white sensor noise (standard deviation, SI), None where
    the trial is sampled too slowly to read it (under 100 Hz)."""
    from model.gap.pipeline.floor import white_sd

    if trial.dt > 0.01 or trial.n < 4000:
        return {ch: None for ch in chans if trial.has(ch)}
    return {ch: white_sd(trial.get(ch), trial.dt) for ch in chans if trial.has(ch)}


def modes(config: str, values: dict | None) -> dict:
    p = make_params(config, values)
    eq = model.equilibrium(config, p)
    return {"config": config, "modes": model.modes(config, p),
            "equilibrium": dict(zip(configs.OUTPUTS, [float(v) for v in eq]))}


def frequency_response(config: str, values: dict | None, fmin: float, fmax: float,
                       n: int) -> dict:
    if not (0 < fmin < fmax) or not 2 <= n <= 5000:
        raise ConfigError("need 0 < fmin < fmax and 2 <= n <= 5000")
    p = make_params(config, values)
    fr = model.frequency_response(config, p, np.geomspace(fmin, fmax, n))
    H = fr["H"]
    return {"config": config, "frequency_hz": fr["frequency_hz"].tolist(),
            "inputs": list(fr["inputs"]), "outputs": list(fr["outputs"]),
            "magnitude": np.abs(H).tolist(),
            "phase_deg": np.degrees(np.unwrap(np.angle(H), axis=0)).tolist(),
            "modes": model.modes(config, p)}


# ---- jobs (run in a worker process) ---------------------------------------------------
def _trials(store, ids, what):
    if not ids:
        raise ConfigError(f"{what}: give at least one trial id")
    return {store.trial(i)["name"] + f" [{i}]": store.load_trial(i) for i in ids}


def _identify(req, store, progress, cancel, ex):
    from model.identification.batch import identify_many
    from model.identification.options import IdentifyOptions
    from model.reports.identify import result_document

    config = req["config"]
    batch = req.get("train_sets")
    sets = ([_trials(store, ids, f"train_sets[{k}]") for k, ids in enumerate(batch)]
            if batch else [_trials(store, req.get("train"), "train")])
    val = _trials(store, req.get("validate") or [], "validate") if req.get("validate") else {}
    init = make_params(config, req.get("params"), initial=True, bounds=req.get("bounds"))
    options = IdentifyOptions(free=req.get("free"), fixed=req.get("fixed"))
    results = identify_many(config, [list(t.values()) for t in sets], options, init=init,
                            executor=ex, progress=progress, cancel=cancel)
    docs = [result_document(res, train, val) for res, train in zip(results, sets)]
    return {"batch": docs} if batch else docs[0]


def _sweep(req, store, progress, cancel, ex):
    from model.analysis.sweep import sweep

    config = req["config"]
    p = make_params(config, req.get("params"), bounds=req.get("bounds"))
    res = sweep(config, p, grid(req["amplitudes"], "amplitudes"),
                grid(req["frequencies"], "frequencies"), input=req.get("input"),
                progress=progress, cancel=cancel, executor=ex)
    return res.to_dict()


def _gap(req, store, progress, cancel, ex):
    from model.gap import GapRules, diagnose

    config = req["config"]
    train = _trials(store, req.get("train"), "train")
    val = _trials(store, req.get("validate"), "validate")
    base = (make_params(config, req["params"], bounds=req.get("bounds"))
            if req.get("params") else None)
    # without a baseline it is identified: from the paper's initial values, in these bounds
    start = (make_params(config, None, initial=True, bounds=req["bounds"])
             if req.get("bounds") and base is None else None)
    res = diagnose(config, list(train.values()), list(val.values()), baseline=base,
                   initial=start,
                   effects=req.get("effects"), progress=progress, cancel=cancel,
                   executor=ex, rules=GapRules(discover=req.get("discover", "auto")))
    return res.document


def _power(req, store, progress, cancel, ex):
    from model.analysis.power import map_document, power_map

    config = req["config"]
    p = make_params(config, req.get("params"), bounds=req.get("bounds"))
    return map_document(power_map(config, p, grid(req["dampings"], "dampings"),
                     grid(req["frequencies"], "frequencies"),
                     amplitude=float(req.get("amplitude", 2.0)), progress=progress))


def _simulate(req, store, progress, cancel, ex):
    trial = store.load_trial(req["trial_id"]) if req.get("trial_id") else None
    progress(0.1, "simulating")
    return simulate(req, trial)


_RUNNERS = {"identify": _identify, "sweep": _sweep, "gap": _gap, "power": _power,
            "simulate": _simulate}


def executor(scheduler: str = ""):
    """The model's executor for a Dask address, or the local one."""
    from model.runtime.executor import LocalExecutor, make_executor

    return make_executor(scheduler) if scheduler else LocalExecutor()


def run_job(kind: str, request: dict, store, progress, cancel, executor=None) -> dict:
    from model.runtime.executor import LocalExecutor

    return _RUNNERS[kind](request, store, progress, cancel, executor or LocalExecutor())
