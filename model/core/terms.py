"""Extra-torque terms beyond the catalogue (docs/effects.md).

A :class:`Term` is one function of the measured and model signals, with a coefficient, added
as a torque on one joint (``swing`` or ``pendulum``, the relative joint). Terms act in the
``nonlinear`` variant only, through the parameter vector's term slots
(:data:`model.core.layout.XJ`, ``XT``, ``XC``: joint code, term code, coefficient), which the
compiled integrator's extra-torque copy reads (:mod:`model.sim.integrate`).

Symbols (docs/effects.md; the joint's own angle and velocity are ``theta`` and
``omega`` below): ``theta_swing``, ``theta_rel``, ``omega_swing``, ``omega_rel``,
``tau_swing``, ``tau_gen`` (the model's inputs), ``tau_s`` (the spring torque on the
pendulum joint), ``tau_g`` (the joint's gravity torque), ``t_frac`` (time since the trial's
start over its duration); ``sign`` is the model's tanh(omega/omega_c).

Each term kind is a :class:`TermKind`: its code (a dissipative kind's drifting copy,
``t_<name>`` = t_frac x it, has its code + :data:`DRIFT`; never renumber one: saved
parameter vectors and the compiled basis of :mod:`model.core.dynamics` use it), its
expression with the joint's symbols, which joints and configurations it exists for, whether
it is dissipative (a friction shape, the ones ``t_frac`` multiplies), and whether the
discovery library offers it (``library``): kinds outside the library exist so that the
bench emulator can add forces that discovery was not told about.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from .errors import ParameterError

__all__ = ["TermKind", "Term", "KINDS", "JOINTS", "MAX_TERMS", "kinds_for", "term_name",
           "split_term", "is_term_name"]

#: joint codes of the term slots
JOINTS = {"swing": 0, "pendulum": 1}
#: term slots of the parameter vector
MAX_TERMS = 4

#: symbol names of each joint: its angle, its velocity, the other joint's velocity
_SYMBOLS = {"swing": ("theta_swing", "omega_swing", "omega_rel"),
            "pendulum": ("theta_rel", "omega_rel", "omega_swing")}


@dataclass(frozen=True)
class TermKind:
    name: str
    code: int
    #: the expression with {theta}, {omega}, {other} for the joint's symbols
    template: str
    dissipative: bool = False
    #: in the discovery library (False: the emulator's own, for the self-check)
    library: bool = True
    #: needs the spring (not in the swing configuration's swing joint)
    spring: bool = False
    #: needs the other joint (system only)
    other: bool = False
    #: needs the generator input (not in swing) or the swing input (not in pendulum)
    needs_gen: bool = False
    needs_swing: bool = False
    #: the joint it is offered on (None: both)
    joint: str | None = None
    #: offered alone (False: it is one of the baseline's own terms, b omega or mu sign(omega),
    #: which the joint's refit frees anyway; only its t_frac copy is in the library)
    alone: bool = True

    def expression(self, joint: str) -> str:
        th, om, ot = _SYMBOLS[joint]
        return self.template.format(theta=th, omega=om, other=ot)

    def exists(self, config: str, joint: str) -> bool:
        joints = {"swing": ("swing",), "pendulum": ("pendulum",),
                  "system": ("swing", "pendulum")}[config]
        if joint not in joints or (self.joint is not None and joint != self.joint):
            return False
        if self.spring and config == "swing":
            return False
        if self.other and config != "system":
            return False
        if self.needs_gen and config == "swing":
            return False
        return not (self.needs_swing and config == "pendulum")


def _k(name, code, template, **kw) -> TermKind:
    return TermKind(name, code, template, **kw)


_ALL: tuple[TermKind, ...] = (
    # velocity powers and friction shapes
    _k("omega", 0, "{omega}", dissipative=True, alone=False),
    _k("omega_abs_omega", 1, "{omega}*abs({omega})", dissipative=True),
    _k("omega_cubed", 2, "{omega}**3", dissipative=True),
    _k("coulomb", 3, "sign({omega})", dissipative=True, alone=False),
    _k("stribeck_0.03", 4, "sign({omega})*exp(-({omega}/0.03)**2)", dissipative=True),
    _k("stribeck_0.1", 5, "sign({omega})*exp(-({omega}/0.1)**2)", dissipative=True),
    _k("stribeck_0.3", 6, "sign({omega})*exp(-({omega}/0.3)**2)", dissipative=True),
    # load-dependent Coulomb friction
    _k("abs_tau_s_coulomb", 7, "abs(tau_s)*sign({omega})", dissipative=True, spring=True,
       joint="pendulum"),
    _k("abs_tau_g_coulomb", 8, "abs(tau_g)*sign({omega})", dissipative=True),
    # deflection-dependent damping
    _k("theta2_omega", 9, "{theta}**2*{omega}", dissipative=True),
    _k("abs_theta_omega", 10, "abs({theta})*{omega}", dissipative=True),
    # deflection-dependent Coulomb friction (a preload that varies with the angle)
    _k("theta2_coulomb", 32, "{theta}**2*sign({omega})", dissipative=True),
    _k("abs_theta_coulomb", 33, "abs({theta})*sign({omega})", dissipative=True),
    # Coulomb friction localised about the zero angle (a rough spot, a belt splice)
    _k("local_coulomb_0.03", 34, "exp(-({theta}/0.03)**2)*sign({omega})", dissipative=True),
    _k("local_coulomb_0.1", 35, "exp(-({theta}/0.1)**2)*sign({omega})", dissipative=True),
    _k("local_coulomb_0.3", 36, "exp(-({theta}/0.3)**2)*sign({omega})", dissipative=True),
    # angle harmonics and odd powers
    _k("sin_theta", 11, "sin({theta})"),
    _k("sin_2theta", 12, "sin(2*{theta})"),
    _k("sin_3theta", 13, "sin(3*{theta})"),
    _k("cos_theta", 14, "cos({theta})"),
    _k("theta", 15, "{theta}"),
    _k("theta_cubed", 16, "{theta}**3"),
    _k("theta_fifth", 17, "{theta}**5"),
    # the inputs and their products with states
    _k("tau_gen", 18, "tau_gen", needs_gen=True),
    _k("tau_swing", 19, "tau_swing", needs_swing=True),
    _k("tau_gen_theta", 20, "tau_gen*{theta}", needs_gen=True),
    _k("tau_gen_omega", 21, "tau_gen*{omega}", needs_gen=True),
    _k("tau_swing_theta", 22, "tau_swing*{theta}", needs_swing=True),
    _k("tau_swing_omega", 23, "tau_swing*{omega}", needs_swing=True),
    # coupling through the other joint (system)
    _k("other_omega", 27, "{other}", other=True),
    _k("other_coulomb", 28, "sign({other})", other=True),
    # the model's own torques scaled, and a constant
    _k("tau_s", 29, "tau_s", spring=True, joint="pendulum"),
    _k("tau_g", 30, "tau_g"),
    _k("constant", 31, "1"),
    # the emulator's own forces, not in the library: the self-check's out-of-catalogue
    # causes must not all be library terms
    _k("bump_coulomb", 40, "exp(-({theta}/0.05)**2)*sign({omega})", dissipative=True,
       library=False),
    _k("warmup_omega", 41, "(1-exp(-3*t_frac))*{omega}", dissipative=True, library=False),
    _k("cos_theta_omega", 42, "cos(4*{theta})*{omega}", dissipative=True, library=False),
)

#: code offset of a term kind times t_frac (the compiled basis multiplies by t_frac above it)
DRIFT = 100

# a dissipative parameter that drifts in a trial: t_frac x each dissipative library kind
_ALL = _ALL + tuple(
    TermKind("t_" + k.name, DRIFT + k.code, "t_frac*" + (k.template if "*" not in k.template
                                                          else f"({k.template})"),
             dissipative=True, library=True, spring=k.spring, joint=k.joint)
    for k in _ALL if k.dissipative and k.library)

KINDS: dict[str, TermKind] = {k.name: k for k in _ALL}


def kinds_for(config: str, joint: str, *, library: bool = True) -> list[TermKind]:
    """The term kinds that exist on ``joint`` in ``config`` (by default the discovery
    library's: not the emulator's own, not the baseline's own terms alone)."""
    return [k for k in _ALL if k.exists(config, joint)
            and (not library or (k.library and k.alone))]


def term_name(joint: str, kind: str) -> str:
    """The name a term's coefficient goes by as a parameter: ``term:JOINT:KIND``."""
    return f"term:{joint}:{kind}"


def is_term_name(text: str) -> bool:
    return text.startswith("term:")


def split_term(text: str) -> tuple[str, str]:
    """(joint, kind) of a term coefficient's name, or ParameterError naming it."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] != "term" or parts[1] not in JOINTS or parts[2] not in KINDS:
        raise ParameterError(f"{text!r} is not a term coefficient (term:JOINT:KIND with JOINT "
                             f"swing or pendulum, e.g. term:pendulum:theta2_omega)", text)
    return parts[1], parts[2]


@dataclass(frozen=True)
class Term:
    """One extra torque on ``joint``: ``coefficient`` x the term kind's expression (N m)."""

    joint: str
    kind: str
    coefficient: float

    def __post_init__(self):
        if self.joint not in JOINTS:
            raise ParameterError(f"a term acts on joint swing or pendulum, not "
                                 f"{self.joint!r}", "joint")
        if self.kind not in KINDS:
            raise ParameterError(f"unknown term kind {self.kind!r}; known: "
                                 f"{', '.join(KINDS)}", "kind")
        c = self.coefficient
        if isinstance(c, bool) or not isinstance(c, numbers.Real) or not math.isfinite(c):
            raise ParameterError(f"term {self.kind}: the coefficient must be a finite number",
                                 "coefficient")
        object.__setattr__(self, "coefficient", float(c))

    def check_config(self, config: str) -> None:
        if not KINDS[self.kind].exists(config, self.joint):
            raise ParameterError(f"term {self.kind} does not exist on the {self.joint} joint "
                                 f"in config {config!r}", "terms")

    @property
    def name(self) -> str:
        return term_name(self.joint, self.kind)

    @property
    def expression(self) -> str:
        return KINDS[self.kind].expression(self.joint)

    def to_dict(self) -> dict:
        return {"joint": self.joint, "kind": self.kind, "coefficient": self.coefficient,
                "expression": self.expression}

    @classmethod
    def from_dict(cls, d) -> "Term":
        try:
            return cls(d["joint"], d["kind"], d["coefficient"])
        except (KeyError, TypeError):
            raise ParameterError("a term needs 'joint', 'kind' and 'coefficient'",
                                 "terms") from None
