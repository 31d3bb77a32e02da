"""ipwec model package: the inverted-pendulum wave energy converter bench (docs/model.md).

Equations of motion of the ``swing``, ``pendulum`` and ``system`` configurations in
``nonlinear`` and ``linear`` variants, a compiled RK4 simulator (single and batch), the
zero-input equilibrium, energy, exact linearisation (modes, frequency response), the
excitation signals of the paper's protocol, fit/RMSE/THD metrics and trial files.
All quantities are SI (s, m, kg, N m, rad, rad/s).
"""

from .core.jit_cache import configure as _configure_jit_cache

_configure_jit_cache()  # before any compiled module is imported

from .core.configs import CONFIGS, INPUTS, MEASURED, OUTPUTS, VARIANTS
from .sim.equilibrium import equilibrium, total_energy
from .core.errors import (ConfigError, IpwecError, ParameterError, SimulationDiverged,
                     TrialError)
from .data.evaluate import score, simulate_trial
from .sim.lti import LTIModel, frequency_response, lti, modes
from .data.metrics import fit_percent, rmse, thd_percent
from .core.params import ParamSet, default_params, initial_params, param_specs
from .data.signals import filtered_noise, pink_multisine, sine
from .sim.simulate import SimulationResult, simulate, simulate_batch
from .core.spring import SpringCurve
from .data.trials import Trial, read_trial, trial_from_arrays, write_trial

__all__ = [
    "CONFIGS", "VARIANTS", "INPUTS", "OUTPUTS", "MEASURED",
    "ParamSet", "default_params", "initial_params", "param_specs", "SpringCurve",
    "simulate", "simulate_batch", "SimulationResult", "simulate_trial", "score",
    "equilibrium", "total_energy",
    "lti", "LTIModel", "modes", "frequency_response",
    "pink_multisine", "filtered_noise", "sine",
    "fit_percent", "rmse", "thd_percent",
    "Trial", "read_trial", "write_trial", "trial_from_arrays",
    "IpwecError", "ConfigError", "ParameterError", "TrialError", "SimulationDiverged",
]

__version__ = "0.1.0"
