"""ipwec model package: the inverted-pendulum wave energy converter bench, as SPEC.md defines it.

Equations of motion of the ``swing``, ``pendulum`` and ``system`` configurations in
``nonlinear`` and ``linear`` variants, a compiled RK4 simulator (single and batch), the
zero-input equilibrium, energy, exact linearisation (modes, frequency response), the
excitation signals of the paper's protocol, fit/RMSE/THD metrics and trial files.
All quantities are SI (s, m, kg, N m, rad, rad/s).
"""

from .configs import CONFIGS, INPUTS, MEASURED, OUTPUTS, VARIANTS
from .state import equilibrium, total_energy
from .errors import (ConfigError, IpwecError, ParameterError, SimulationDiverged,
                     TrialError)
from .evaluate import score, simulate_trial
from .lti import LTIModel, frequency_response, lti, modes
from .metrics import fit_percent, rmse, thd_percent
from .params import ParamSet, default_params, initial_params, param_specs
from .signals import filtered_noise, pink_multisine, sine
from .simulate import SimulationResult, simulate, simulate_batch
from .spring import SpringCurve
from .trials import Trial, read_trial, trial_from_arrays, write_trial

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
