"""Power take-off (PTO): the generator as a damper, and the power it absorbs.

Model
-----
The generator torque (docs/model.md: input ``tau_gen``, N m, acting through the gearbox
N_1 so that N_1 tau_gen is the torque on the pendulum joint) is the PTO law

    tau_gen = -c omega_rel  [ - k_pto (theta_rel - theta_rel,eq) ]

with c >= 0 in N m s/rad (per rad/s of the *joint*; a damper of c_g on the generator shaft,
tau_gen = -c_g N_1 omega_rel, is c = N_1 c_g) and the optional PTO stiffness k_pto in N m/rad
acting about the rest angle theta_rel,eq (so it does not move the rest state).

Folding the damper into b_rel (exact). In the equations of motion the generator enters
as +N_1 tau_gen in the pendulum equation (Q2, and the 1-DOF pendulum) and as -N_1 tau_gen
in the swing equation (Q1), exactly as the joint friction Fr = -b_rel omega_rel - ... does
(+Fr in Q2, -Fr in Q1). With tau_gen = -c omega_rel, N_1 tau_gen = -(N_1 c) omega_rel, so
the PTO is b_rel -> b_rel + N_1 c in every configuration that has the pendulum, in both the
nonlinear and the linear variant and in the LTI model (:func:`fold_damping`). The
simulator takes input torques as given arrays, so this is how the damper is simulated
(fast, and batchable with :func:`model.simulate_batch`).

PTO stiffness. k_pto cannot be folded into an existing parameter in general (the spring
acts through the backlash in series and has the theta_s offset). It is implemented
exactly in another way: in closed loop (:func:`simulate_pto`) the one compiled RK4 of
:mod:`model.sim.integrate` evaluates

    tau_gen = tau_gen,ext - c omega_rel - k_pto (theta_rel - theta_rel,eq)

at every RK stage (:class:`model.sim.simulate.PTOLaw`: the PTO gains are slots of the
parameter vector, as the effects are), with the same step and the same zero-order hold of
the external inputs as :func:`model.simulate`. With k_pto = 0 it agrees with the folded
simulation to rounding (the tests check this). In the LTI model the PTO is state feedback:
A_cl = A - B_gen (c C_omega_rel + k_pto C_theta_rel) (:func:`pto_lti`). The PTO torque is
not subject to an ``input_delay`` effect on tau_gen (that effect delays the external
tau_gen array only).

Power
-----
The mechanical power the generator takes from the rig is minus its torque times its shaft
speed: the shaft turns at N_1 omega_rel (gearbox), so

    P_mech(t) = -tau_gen (N_1 omega_rel) = N_1 c omega_rel^2 + N_1 k_pto (theta_rel -
                theta_rel,eq) omega_rel

(equivalently minus the joint torque N_1 tau_gen times the joint speed omega_rel). The
absorbed power is the part converted by the damper,

    P(t) = N_1 c omega_rel(t)^2   [W]

which is >= 0 for c >= 0 by construction. The stiffness term is the time derivative of
the energy N_1 k_pto (theta_rel - theta_rel,eq)^2 / 2 stored reactively in the PTO, so
it averages to zero over whole steady-state periods; it is reported apart
(``mean_mechanical_power_w``). Friction losses (b_rel, mu_2) are not counted as absorbed.

Configurations: ``system`` (the swing drives the pendulum) and ``pendulum`` (swing locked;
its only input is tau_gen itself, so it can only be driven through the same generator
shaft or released from an initial state). ``swing`` has no generator.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.configs import OUTPUTS, check_config, check_variant
from ..core.errors import ConfigError
from ..sim.lti import LTIModel, lti
from ..core.params import ParamSet
from ..sim.simulate import PTOLaw, SimulationResult, simulate, simulate_batch
from ..sim.equilibrium import equilibrium

__all__ = ["fold_damping", "pto_lti", "simulate_pto", "absorbed_power",
           "linear_power", "optimal_damping_linear", "power_map", "map_document"]

_NO_GENERATOR = ("config 'swing' has no generator (the pendulum is locked to the swing): "
                 "absorbed power needs config 'system' or 'pendulum'")
_PENDULUM_MAP = ("config 'pendulum': the swing is locked, so the only input is tau_gen, which "
                 "is the PTO itself; a sine-driven power map makes no physical sense there. "
                 "Use config 'system' (the swing drive tau_swing excites the pendulum)")


def _check_pto_config(config: str) -> str:
    check_config(config)
    if config == "swing":
        raise ConfigError(_NO_GENERATOR)
    return config


def _check_damping(c, name: str = "damping") -> float:
    try:
        c = float(c)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number (N m s/rad), got {c!r}") from None
    if not (math.isfinite(c) and c >= 0):
        raise ConfigError(f"{name} must be >= 0 N m s/rad (a passive damper), got {c!r}")
    return c


def _check_params(config: str, params: ParamSet) -> None:
    if not isinstance(params, ParamSet):
        raise ConfigError("params must be a ParamSet (see model.default_params)")
    if params.config != config:
        raise ConfigError(f"params are for config {params.config!r}, not {config!r}")


def fold_damping(params: ParamSet, c: float) -> ParamSet:
    """``params`` with the PTO damper folded in: b_rel -> b_rel + N_1 c (exact, see module).

    The upper bound of b_rel is widened when needed (a strong PTO is not a fit result).
    """
    c = _check_damping(c)
    if params.config == "swing":
        raise ConfigError(_NO_GENERATOR)
    b = params["b_rel"] + params["N_1"] * c
    lo, hi = params.bound("b_rel")
    return params.replace(bounds={"b_rel": (lo, max(hi, b))}, b_rel=b)


def pto_lti(config: str, params: ParamSet, c: float, k_pto: float = 0.0) -> LTIModel:
    """LTI model (:func:`model.lti`) of ``config`` with the PTO closed around it.

    The damper is folded into b_rel; the stiffness is the state feedback
    A -> A - k_pto B_gen C_theta_rel (B_gen: the tau_gen column, C_theta_rel: the theta_rel
    output row). The inputs stay (tau_swing, tau_gen): tau_gen is now an external torque
    added to the PTO's.
    """
    _check_pto_config(config)
    _check_params(config, params)
    sys = lti(config, fold_damping(params, c))
    if k_pto:
        ig = sys.inputs.index("tau_gen")
        it = sys.outputs.index("theta_rel")
        A = sys.A - float(k_pto) * np.outer(sys.B[:, ig], sys.C[it])
        sys = LTIModel(sys.config, A, sys.B, sys.C, sys.D, sys.states, sys.inputs,
                       sys.outputs, sys.equilibrium)
    return sys


# ---- closed-loop integration (PTO stiffness) -------------------------------------------
def _inputs(config, tau_swing, tau_gen, n):
    if config == "pendulum" and tau_swing is not None:
        raise ConfigError("config 'pendulum' has no tau_swing input (the swing is locked); "
                          "drive it through tau_gen or release it from x0")
    arrays = [np.ravel(np.asarray(u, dtype=float)) for u in (tau_swing, tau_gen)
              if u is not None]
    if arrays:
        n = arrays[0].size
        if any(a.size != n for a in arrays):
            raise ConfigError("tau_swing and tau_gen differ in length")
    if n is None or n < 2:
        raise ConfigError("give an input torque array or the number of samples n (>= 2)")
    return n


def simulate_pto(config: str, params: ParamSet, c: float, *, k_pto: float = 0.0,
                 tau_swing=None, tau_gen=None, dt: float, x0=None,
                 variant: str = "nonlinear", substeps: int = 1, n: int | None = None,
                 closed_loop: bool | None = None) -> SimulationResult:
    """Simulate ``config`` with the PTO law closed around it (see the module docstring).

    ``tau_gen`` (optional) is an external generator torque added to the PTO's. With
    k_pto = 0 the damper is folded into b_rel and :func:`model.simulate` runs; otherwise
    (or with ``closed_loop=True``) the closed-loop RK4 evaluates the PTO law at every stage.
    ``x0`` as in :func:`model.simulate` (default: the zero-input rest state).
    """
    _check_pto_config(config)
    _check_params(config, params)
    check_variant(variant)
    c = _check_damping(c)
    k_pto = float(k_pto)
    if not math.isfinite(k_pto):
        raise ConfigError(f"k_pto must be finite, got {k_pto!r}")
    n = _inputs(config, tau_swing, tau_gen, n)
    if closed_loop is None:
        closed_loop = k_pto != 0.0
    if not closed_loop:
        return simulate(config, fold_damping(params, c), tau_swing=tau_swing, tau_gen=tau_gen,
                        dt=dt, x0=x0, variant=variant, substeps=substeps, n=n)
    return _simulate_closed_loop(config, params, c, k_pto, tau_swing, tau_gen, dt, x0, variant,
                                 substeps, n)


def _simulate_closed_loop(config, params, c, k_pto, tau_swing, tau_gen, dt, x0, variant,
                          substeps, n) -> SimulationResult:
    """:func:`simulate_pto`'s closed loop: simulate() with the PTO law about the rest angle."""
    th_ref = float(equilibrium(config, params, variant)[1])
    return simulate(config, params, tau_swing=tau_swing, tau_gen=tau_gen, dt=dt, x0=x0,
                    variant=variant, substeps=substeps, n=n,
                    pto=PTOLaw(c, k_pto, th_ref))


def _settle_index(n: int, dt: float, settle_s) -> tuple[int, float]:
    if settle_s is None:
        settle_s = min(20.0, 0.2 * n * dt)
    settle_s = float(settle_s)
    if not (math.isfinite(settle_s) and settle_s >= 0):
        raise ConfigError(f"settle_s must be >= 0 s, got {settle_s!r}")
    i = int(round(settle_s / dt))
    if i >= n - 1:
        raise ConfigError(f"settle_s = {settle_s:g} s leaves no samples of the "
                          f"{n * dt:g} s record to average")
    return i, settle_s


def absorbed_power(config: str, params: ParamSet, c: float, *, tau_swing=None, tau_gen=None,
                   dt: float, x0=None, settle_s: float | None = None, k_pto: float = 0.0,
                   variant: str = "nonlinear", substeps: int = 1,
                   n: int | None = None) -> dict:
    """Power absorbed by the PTO damper c (N m s/rad) for given input torques.

    ``config``: "system" (drive with ``tau_swing``) or "pendulum" (no swing input: drive
    through ``tau_gen``, an external torque on the generator shaft added to the PTO's, or
    release from ``x0`` with ``n`` samples). ``settle_s``: start of the averaging window, s
    (default min(20 s, 20 % of the record)). Returns {"mean_power_w" (mean of P(t) = N_1 c
    omega_rel^2 over the samples from settle_s on), "mean_mechanical_power_w" (of
    -tau_gen,PTO N_1 omega_rel, differs only with k_pto), "power_w" (P(t) array), "t",
    "settle_s", "samples", "damping", "k_pto", "result" (the SimulationResult)}.
    """
    _check_pto_config(config)
    res = simulate_pto(config, params, c, k_pto=k_pto, tau_swing=tau_swing, tau_gen=tau_gen,
                       dt=dt, x0=x0, variant=variant, substeps=substeps, n=n)
    c = float(c)
    N1 = params["N_1"]
    w = res.omega_rel
    p_abs = N1 * c * w * w
    i0, settle_s = _settle_index(res.t.size, dt, settle_s)
    th_ref = res.info.get("pto", {}).get("theta_rel_eq", 0.0)
    p_mech = p_abs + N1 * float(k_pto) * (res.theta_rel - th_ref) * w
    return {"mean_power_w": float(np.mean(p_abs[i0:])),
            "mean_mechanical_power_w": float(np.mean(p_mech[i0:])),
            "power_w": p_abs, "t": res.t, "settle_s": settle_s, "samples": int(res.t.size - i0),
            "damping": c, "k_pto": float(k_pto), "result": res}


# ---- linear model ----------------------------------------------------------------------
def _check_map_config(config: str) -> None:
    check_config(config)
    if config == "swing":
        raise ConfigError(_NO_GENERATOR)
    if config == "pendulum":
        raise ConfigError(_PENDULUM_MAP)


class _LinearPTO:
    """Closed-loop LTI matrices of the system for many dampings at once.

    A is affine in b_rel (it enters only Minv dQw), so A(c) = A(0) + c (A(1) - A(0)) with
    both ends from :func:`model.lti` on the folded parameters; k_pto enters as state
    feedback (:func:`pto_lti`).
    """

    def __init__(self, config, params, k_pto=0.0):
        s0 = pto_lti(config, params, 0.0, k_pto)
        s1 = pto_lti(config, params, 1.0, k_pto)
        self.A0, self.dA = s0.A, s1.A - s0.A
        self.sys = s0
        self.b = s0.B[:, s0.inputs.index("tau_swing")]
        self.C = s0.C
        self.iw = s0.outputs.index("omega_rel")
        self.N1 = params["N_1"]

    def A(self, c):
        return self.A0 + np.asarray(c, float)[..., None, None] * self.dA

    def response(self, c, f):
        """Outputs per unit tau_swing at frequency f for dampings c: (len(c), n_out)."""
        A = self.A(np.atleast_1d(c))
        n = A.shape[-1]
        M = 2j * np.pi * float(f) * np.eye(n) - A
        x = np.linalg.solve(M, np.broadcast_to(self.b, A.shape[:-1])[..., None])[..., 0]
        return x @ self.C.T

    def power(self, c, f, amplitude):
        c = np.atleast_1d(np.asarray(c, float))
        hw = self.response(c, f)[:, self.iw]
        return 0.5 * self.N1 * c * (amplitude * np.abs(hw)) ** 2


def linear_power(config: str, params: ParamSet, dampings, frequency: float, amplitude: float,
                 k_pto: float = 0.0) -> np.ndarray:
    """Mean absorbed power (W) of the LTI model for tau_swing = A sin(2 pi f t).

    P = N_1 c |omega_rel|^2 / 2 with |omega_rel| = A |H_{omega_rel, tau_swing}(j 2 pi f)| of
    the closed loop; one value per damping.
    """
    _check_map_config(config)
    _check_params(config, params)
    return _LinearPTO(config, params, k_pto).power(dampings, frequency, amplitude)


def _optimum(lin: _LinearPTO, frequency, amplitude, c_max):
    from scipy.optimize import minimize_scalar

    grid = np.logspace(-4, np.log10(c_max), 281)
    P = lin.power(grid, frequency, amplitude)
    i = int(np.argmax(P))
    lo, hi = np.log10(grid[max(i - 1, 0)]), np.log10(grid[min(i + 1, grid.size - 1)])
    r = minimize_scalar(lambda lc: -lin.power(10.0**lc, frequency, amplitude)[0],
                        bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
    c_opt = float(10.0**r.x)
    p_opt = float(lin.power(c_opt, frequency, amplitude)[0])
    if p_opt < P[i]:
        c_opt, p_opt = float(grid[i]), float(P[i])
    return c_opt, p_opt


def optimal_damping_linear(config: str, params: ParamSet, frequency: float,
                           amplitude: float, *, k_pto: float = 0.0,
                           c_max: float = 1e3) -> tuple[float, float]:
    """(c_opt, P_max): the damping (N m s/rad) maximising the LTI model's mean absorbed
    power (W) for tau_swing = amplitude sin(2 pi frequency t), and that power.

    Searched on a log grid over [1e-4, c_max] N m s/rad, then refined by bounded Brent
    around the best grid point (see :func:`linear_power`). c_opt is independent of the
    amplitude; P_max scales with amplitude^2.
    """
    _check_map_config(config)
    _check_params(config, params)
    frequency = float(frequency)
    if not (math.isfinite(frequency) and frequency > 0):
        raise ConfigError(f"frequency must be > 0 Hz, got {frequency!r}")
    return _optimum(_LinearPTO(config, params, k_pto), frequency, float(amplitude), c_max)


# ---- power map -------------------------------------------------------------------------
def _as_grid(values, name, positive):
    a = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be a non-empty list of finite numbers")
    if positive and np.any(a <= 0):
        raise ConfigError(f"{name} must all be > 0 Hz")
    if not positive and np.any(a < 0):
        raise ConfigError(f"{name} must all be >= 0 N m s/rad (passive dampers)")
    return a


def power_map(config: str, params: ParamSet, dampings, frequencies, *, amplitude: float,
              input: str = "tau_swing", periods: int = 10, settle_s: float | None = None,
              dt: float = 1e-3, x0: str = "linear-steady-state", variant: str = "nonlinear",
              substeps: int = 1, progress=None, max_batch_mb: float = 256.0) -> dict:
    """Mean absorbed power (W) for a sine drive, on a damping x frequency grid.

    The swing is driven by tau_swing = ``amplitude`` sin(2 pi f t) (N m), for each damping
    c (N m s/rad, the PTO folded into b_rel) and frequency f (Hz). Only ``system`` has such
    a map (``pendulum``: the only input would be the PTO itself; ``swing``: no generator).

    Each run starts at ``x0`` = "linear-steady-state" (the rest state plus the LTI model's
    steady-state response at t = 0, which removes most of the start-up transient) or
    "equilibrium"; after ``settle_s`` (default: 3 / (slowest closed-loop decay rate of the
    grid), clipped to [3 periods, 60 s]) the mean of P(t) = N_1 c omega_rel^2 is taken over
    the last ``periods`` whole periods of the record. Runs go through
    :func:`model.simulate_batch` in parallel, all dampings of one frequency sharing one
    input array, in batches of at most ``max_batch_mb`` of output.

    Returns {"power_w": (n_damping, n_frequency) array (NaN where a run diverged),
    "linear_power_w": the LTI model's, "dampings", "frequencies", "best_damping",
    "best_power_w" (per frequency, on the grid), "linear_optimum": {"damping", "power_w"}
    (per frequency, :func:`optimal_damping_linear`), "settle_s", "periods", "dt",
    "amplitude", "config", "variant", "x0", "diverged" (count)}.
    """
    C, F, amplitude, periods = _check_map_request(config, params, dampings, frequencies,
                                                  amplitude, input, periods, dt, x0, variant)
    lin = _LinearPTO(config, params)
    settle = _map_settle_times(lin, C, F, settle_s)
    power, lin_power, diverged = _map_runs(config, params, lin, C, F, settle, amplitude,
                                           periods, dt, x0, variant, substeps, progress,
                                           max_batch_mb)
    best_c, best_p = _best_on_grid(C, power)
    opt = [_optimum(lin, f, amplitude, 1e3) for f in F]
    return {"config": config, "variant": variant, "input": input, "amplitude": amplitude,
            "dampings": C, "frequencies": F, "power_w": power, "linear_power_w": lin_power,
            "best_damping": best_c, "best_power_w": best_p,
            "linear_optimum": {"damping": np.array([o[0] for o in opt]),
                               "power_w": np.array([o[1] for o in opt])},
            "settle_s": settle, "periods": periods, "dt": float(dt), "x0": x0,
            "diverged": diverged}


def _check_map_request(config, params, dampings, frequencies, amplitude, input, periods, dt,
                       x0, variant):
    """Validate a :func:`power_map` request; returns (dampings, frequencies, amplitude,
    periods) as arrays, float and int."""
    _check_map_config(config)
    _check_params(config, params)
    check_variant(variant)
    if input != "tau_swing":
        raise ConfigError(f"power map input must be 'tau_swing' (the swing drive), got "
                          f"{input!r}: tau_gen is the PTO itself")
    if x0 not in ("linear-steady-state", "equilibrium"):
        raise ConfigError(f"x0 must be 'linear-steady-state' or 'equilibrium', got {x0!r}")
    C = _as_grid(dampings, "dampings", positive=False)
    F = _as_grid(frequencies, "frequencies", positive=True)
    amplitude = float(amplitude)
    if not math.isfinite(amplitude):
        raise ConfigError(f"amplitude must be finite, got {amplitude!r}")
    if int(periods) != periods or periods < 1:
        raise ConfigError(f"periods must be a positive integer, got {periods!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt must be a positive number of seconds, got {dt!r}")
    if np.any(1.0 / F < 4 * dt):
        raise ConfigError(f"frequencies up to {F.max():g} Hz need dt < 1/(4 f); got dt {dt:g}")
    return C, F, amplitude, int(periods)


def _map_settle_times(lin: _LinearPTO, C, F, settle_s) -> np.ndarray:
    """Per frequency, the time (s) a run settles before it is measured: ``settle_s``, or
    3 / (slowest closed-loop decay rate over the dampings) clipped to [3 periods, 60 s]."""
    if settle_s is None:
        rates = [-np.max(np.linalg.eigvals(lin.A(c)).real) for c in C]
        slow = max(min(rates), 1e-9)
        return np.clip(3.0 / slow, 3.0 / F, 60.0)
    settle_s = float(settle_s)
    if not (math.isfinite(settle_s) and settle_s >= 0):
        raise ConfigError(f"settle_s must be >= 0 s, got {settle_s!r}")
    return np.full(F.size, settle_s)


def _map_runs(config, params, lin, C, F, settle, amplitude, periods, dt, x0, variant,
              substeps, progress, max_batch_mb):
    """Simulate every (damping, frequency) of the map in batches of frequencies.

    Returns (power (nd, nf) W, NaN where a run diverged; the LTI model's power; the number
    of diverged runs).
    """
    plist = [fold_damping(params, c) for c in C]
    nd, nf = C.size, F.size
    window = np.round(periods / F / dt).astype(int)
    need = np.ceil(settle / dt).astype(int) + window + 1
    eq = equilibrium(config, params, variant)
    power = np.full((nd, nf), np.nan)
    lin_power = np.empty((nd, nf))
    diverged = 0
    per_run = 32.0 * need.max() / 1e6
    chunk = max(1, int(max_batch_mb // max(per_run * nd, 1e-9)))
    iw = OUTPUTS.index("omega_rel")
    N1 = params["N_1"]
    done = 0
    for start in range(0, nf, chunk):
        js = np.arange(start, min(nf, start + chunk))
        n = int(need[js].max())
        t = dt * np.arange(n)
        U = np.stack([amplitude * np.sin(2 * np.pi * F[j] * t) for j in js])
        X0 = np.tile(eq, (nd * js.size, 1))
        for a, j in enumerate(js):
            lin_power[:, j] = lin.power(C, F[j], amplitude)
            if x0 == "linear-steady-state":
                Y = lin.response(C, F[j])  # (nd, 4) per unit input, outputs in OUTPUTS order
                X0[a * nd:(a + 1) * nd] += amplitude * Y.imag
        runs = [plist[i] for _ in js for i in range(nd)]
        idx = np.repeat(np.arange(js.size), nd)
        out, status = simulate_batch(config, runs, tau_swing=U, dt=dt, x0=X0, variant=variant,
                                     substeps=substeps, input_index=idx)
        for a, j in enumerate(js):
            w = out[a * nd:(a + 1) * nd, n - window[j]:, iw]
            ok = status[a * nd:(a + 1) * nd] < 0
            power[ok, j] = N1 * C[ok] * np.mean(w[ok] ** 2, axis=1)
            diverged += int((~ok).sum())
        done += js.size
        if progress is not None:
            progress(done / nf, f"power map: {done}/{nf} frequencies")
    return power, lin_power, diverged


def _best_on_grid(C, power):
    """Per frequency, the damping of the largest finite power on the grid and that power
    (NaN where every run of the frequency diverged)."""
    nf = power.shape[1]
    best_i = np.array([int(np.nanargmax(power[:, j])) if np.any(np.isfinite(power[:, j]))
                       else -1 for j in range(nf)])
    best_c = np.array([C[i] if i >= 0 else np.nan for i in best_i])
    best_p = np.array([power[i, j] if i >= 0 else np.nan for j, i in enumerate(best_i)])
    return best_c, best_p


def _json_safe(x):
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def map_document(result: dict) -> dict:
    """A power-map result as JSON-ready data (lists; NaN as null) with units."""
    doc = _json_safe(result)
    doc["units"] = {"power_w": "W", "linear_power_w": "W", "dampings": "N m s/rad",
                    "frequencies": "Hz", "amplitude": "N m", "settle_s": "s", "dt": "s",
                    "best_damping": "N m s/rad"}
    doc["layout"] = "power_w[i][j]: dampings[i], frequencies[j]"
    doc["power_formula"] = "P = N_1 c omega_rel^2, mean over the last `periods` periods"
    return doc
