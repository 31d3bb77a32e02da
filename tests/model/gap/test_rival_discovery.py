"""A force outside the catalogue that a catalogue effect nearly explains: discovery runs
as a rival and the report part decides.

A deflection-dependent damping (-c theta_rel^2 omega_rel) on the pendulum, emulated by the
foreign bench (white sensors), written as files and read back. Quadratic drag closes part
of its gap on the selection part and is accepted; it leaves a remainder that is
significant against the floor, so discovery runs from the baseline; on the report part
the found force's closure interval lies wholly above the drag's, so the force is the
answer and the drag is named closest. (Seed 7 was the first tried.)
"""

import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest

from model import foreign
from model.data.trials import read_trial
from model.gap.pipeline.diagnosis import diagnose

pytestmark = pytest.mark.slow


def test_a_found_force_that_beats_the_catalogue_on_the_report_part_is_the_answer():
    rng = np.random.default_rng(7)
    rig, sensors = foreign.draw_rig("pendulum", rng), foreign.draw_sensors("spec", rng)
    effect = {"effect": "deflection_damping", "location": "pendulum", "params": {"c": 0.8}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        recs = foreign.trial_set("pendulum", rig, [effect], sensors, 7, duration=200.0)
    with tempfile.TemporaryDirectory() as tmp:
        tr = {k: read_trial(r.to_csv(Path(tmp) / f"{k}.csv"), config="pendulum")
              for k, r in recs.items()}
    doc = diagnose("pendulum", [tr[k] for k in ("train_1", "train_2", "train_3")],
                   [tr["validation"]], seed=7).document
    v = doc["verdict"]
    duel = v["rival_found_force"]
    assert duel["beats_catalogue"], duel
    assert duel["closure_interval_pct"][0] > duel["catalogue_closure_interval_pct"][1]
    assert v["effect"] == "unexplained" and v["effects"] == []
    assert v["closest"] == ["quadratic_drag@pendulum"]
    assert "theta_rel**2*omega_rel" in doc["discovery"]["formula"]
    term = next(t for t in doc["discovery"]["terms"] if t["expression"] == "theta_rel**2*omega_rel")
    assert term["coefficient"] == pytest.approx(-0.8, rel=0.05)
