"""The three rig configurations and the two model variants (docs/model.md)."""

from __future__ import annotations

from .errors import ConfigError

__all__ = [
    "CONFIGS",
    "VARIANTS",
    "OUTPUTS",
    "ANGLE_CHANNELS",
    "INPUTS",
    "MEASURED",
    "CHANNEL_LABELS",
    "CHANNEL_UNITS",
    "INPUT_LABELS",
    "config_code",
    "variant_code",
    "check_config",
    "check_variant",
]

CONFIGS = ("swing", "pendulum", "system")
VARIANTS = ("nonlinear", "linear")

#: The four output channels every simulation reports, in this order (SI units).
OUTPUTS = ("theta_swing", "theta_rel", "omega_swing", "omega_rel")
ANGLE_CHANNELS = ("theta_swing", "theta_rel")

#: Input columns each configuration is driven by.
INPUTS = {
    "swing": ("tau_swing",),
    "pendulum": ("tau_gen",),
    "system": ("tau_swing", "tau_gen"),
}

#: Output channels each configuration actually has (the others are identically zero).
MEASURED = {
    "swing": ("theta_swing", "omega_swing"),
    "pendulum": ("theta_rel", "omega_rel"),
    "system": ("theta_swing", "theta_rel", "omega_swing", "omega_rel"),
}

#: The one table of channel names for people (reports, the dashboard through the API).
CHANNEL_LABELS = {"theta_swing": "swing angle", "theta_rel": "pendulum angle",
                  "omega_swing": "swing velocity", "omega_rel": "pendulum velocity"}
#: SI unit of each output channel and input column.
CHANNEL_UNITS = {"theta_swing": "rad", "theta_rel": "rad", "omega_swing": "rad/s",
                 "omega_rel": "rad/s", "tau_swing": "N m", "tau_gen": "N m"}
#: The input columns for people.
INPUT_LABELS = {"tau_swing": "swing torque", "tau_gen": "generator torque"}

_CONFIG_CODES = {"swing": 0, "pendulum": 1, "system": 2}
_VARIANT_CODES = {"nonlinear": 0, "linear": 1}


def check_config(config: str | None) -> str:
    """Return ``config`` if it names a configuration, else raise :class:`ConfigError`."""
    if config is None or config not in _CONFIG_CODES:
        raise ConfigError(
            f"unknown config {config!r}: expected one of {', '.join(CONFIGS)}"
        )
    return config


def check_variant(variant: str) -> str:
    """Return ``variant`` if it names a model variant, else raise :class:`ConfigError`."""
    if variant not in _VARIANT_CODES:
        raise ConfigError(
            f"unknown variant {variant!r}: expected one of {', '.join(VARIANTS)}"
        )
    return variant


def config_code(config: str) -> int:
    """Integer code of a configuration for the compiled core."""
    return _CONFIG_CODES[check_config(config)]


def variant_code(variant: str) -> int:
    """Integer code of a variant for the compiled core."""
    return _VARIANT_CODES[check_variant(variant)]
