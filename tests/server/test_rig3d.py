"""The 3D view's geometry: proportioned from the parameters, the belt tangent to both
pulleys, the mass where the model puts it, divergence in noise-floor units."""

import math

import numpy as np
import pytest

from server import rig3d


def test_an_identification_result_visibly_changes_the_rig():
    base = rig3d.rig_geometry("system", {})
    heavier = rig3d.rig_geometry("system", {"m_2": 2 * 14.022, "r_2": 0.12, "L_y": 0.45})
    assert heavier["mass_cube"] == pytest.approx(base["mass_cube"] * 2 ** (1 / 3))
    assert heavier["r_2"] == 0.12 and heavier["arm_length"] > base["arm_length"]
    assert heavier["a"] == pytest.approx(0.45 - 0.103) and heavier["ground_z"] < base["ground_z"]
    # a steel cube of the mass: 14.022 kg of steel is about 12 cm across
    assert base["mass_cube"] == pytest.approx((14.022 / 7850) ** (1 / 3))
    swing = rig3d.rig_geometry("swing", {"m_tot": 100.34, "L_y": 0.359, "L_x": 0.0199})
    assert swing["swing_com"] == (-0.0199, -0.359)


def test_the_belt_is_tangent_to_both_pulleys_and_the_spring_turns_n2_times():
    g = rig3d.rig_geometry("system", {"N_2": 0.7})
    assert g["spring_pulley"] == pytest.approx(g["pulley"] / 0.7)
    centres = [(g["pin"], g["pulley"]), (g["spring_center"], g["spring_pulley"])]
    for run in g["belt"]:
        (x1, z1), (x2, z2) = run
        d = np.array([x2 - x1, z2 - z1])
        for (cx, cz), r in centres:
            # the distance from each centre to the run's line is that pulley's radius
            dist = abs(d[0] * (cz - z1) - d[1] * (cx - x1)) / np.linalg.norm(d)
            assert dist == pytest.approx(r, rel=1e-9)


def test_the_mass_is_where_the_model_puts_it():
    g = rig3d.rig_geometry("system", {})
    x, z = rig3d.bob_position(g, 0.0, 0.0)
    assert (x, z) == pytest.approx((g["pin"][0], g["pin"][1] + g["r_2"]))
    # turned by theta_rel relative to the swing, the swing by theta_swing about the pivot
    x, z = rig3d.bob_position(g, 0.0, math.pi / 2)
    assert (x, z) == pytest.approx((g["pin"][0] - g["r_2"], g["pin"][1]))
    r0 = math.hypot(*rig3d.bob_position(g, 0.0, 0.3))
    assert math.hypot(*rig3d.bob_position(g, 0.2, 0.3)) == pytest.approx(r0)


def test_divergence_in_noise_floor_units_and_colours():
    sim = np.zeros((3, 2))
    meas = np.array([[0.0, 0.0], [0.003, 0.01], [0.0, -0.02]])
    d = rig3d.divergence(sim, meas, {"theta_rel": 0.005})
    assert np.isnan(d[:, 0]).all() and d[:, 1] == pytest.approx([0.0, 2.0, 4.0])
    assert rig3d.deflection_color(0.0) == (60, 170, 90)
    assert rig3d.deflection_color(rig3d.QUASI_LINEAR_RAD) == (240, 170, 40)
    assert rig3d.deflection_color(-3.0) == (210, 40, 40)
    assert rig3d.torque_color(0.0, 1.0) == (150, 150, 150)
    assert rig3d.torque_color(2.0, 1.0) == (200, 50, 40)
    assert rig3d.torque_color(-1.0, 1.0) == (40, 90, 210)
