"""Timing of one 300 s system trial (printed, never asserted)."""

import time

import numpy as np

from model.foreign.excitation import Multisine
from model.foreign.record import record
from model.foreign.rig import default_rig
from model.foreign.sensors import draw_sensors


def test_print_time_of_one_300_s_system_trial():
    sensors = draw_sensors("bench", np.random.default_rng(0))
    inputs = {"tau_swing": Multisine(1, 2.0), "tau_gen": Multisine(2, 0.4)}
    start = time.perf_counter()
    rec = record("system", default_rig("system"), [], sensors, inputs, 300.0, 1)
    total = time.perf_counter() - start
    print(f"\n300 s system trial: {total:.2f} s in all, {rec.truth['wall_s']:.2f} s "
          f"integrating ({rec.truth['nfev']} evaluations, {sensors.sample_hz:g} Hz log)")
    assert rec.columns["t"].size == int(300 * sensors.sample_hz) + 1
