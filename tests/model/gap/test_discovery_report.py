"""The discovery's place in the report: the sentence, the section and the found-force plot."""

from types import SimpleNamespace

import numpy as np

import model
from model.core.terms import Term
from model.data.trials import trial_from_arrays
from model.reports.discovery import discovery_figure, discovery_section, discovery_sentence


def _entry(found=True):
    p = model.default_params("pendulum").replace(
        terms=[Term("pendulum", "abs_tau_s_coulomb", -0.02)])
    if not found:
        return {"found": False, "reason": "no library term passes the screen's threshold"}
    return {"found": True, "joint": "pendulum", "formula": "-0.02*abs(tau_s)*sign(omega_rel)",
            "terms": [{"kind": "abs_tau_s_coulomb", "expression": "abs(tau_s)*sign(omega_rel)",
                       "coefficient": -0.02, "stderr": 0.001}],
            "closure_pct": 97.5, "decided_by": "free_run",
            "closure_per_channel_pct": {"theta_rel": 98.0, "omega_rel": 96.0},
            "closest_effect": {"effect": "stribeck_friction", "location": "pendulum",
                               "cosine": 0.42, "close": False},
            "tried": [{"joint": "pendulum", "terms": ["abs_tau_s_coulomb"],
                       "closure_pct": 97.5}],
            "params": p.to_dict()}


def test_the_sentence_says_joint_formula_closure_and_the_nearest_effect():
    s = discovery_sentence(_entry())
    assert "pendulum joint" in s and "-0.02*abs(tau_s)" in s and "97.5 %" in s
    assert "No catalogue effect is close" in s and "stribeck_friction" in s
    assert "No force beyond the catalogue" in discovery_sentence(_entry(False))


def test_the_section_and_the_figure_show_the_found_force():
    doc = {"discovery": _entry()}
    html = discovery_section(doc)
    assert "abs(tau_s)*sign(omega_rel)" in html and "standard error" in html
    t = np.arange(2000) * 0.005
    tr = trial_from_arrays(t, {"theta_rel": 0.2 * np.sin(t), "omega_rel": 0.2 * np.cos(t),
                               "tau_gen": np.sin(t)}, config="pendulum")
    res = SimpleNamespace(document=doc, trials={"validation_1": tr})
    fig = discovery_figure(res, "validation_1")
    y, om = np.asarray(fig.data[0].y), np.asarray(fig.data[1].x)
    moving = np.abs(om) > 0.05
    assert moving.sum() > 100
    # a Coulomb friction scaled by the spring torque: against the motion, never zero
    assert np.all(np.sign(y[moving]) == -np.sign(om[moving]))
    assert discovery_figure(SimpleNamespace(document={}, trials={}), "v") is None
