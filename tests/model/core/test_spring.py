import numpy as np
import pytest

from model import ParameterError, SpringCurve, default_params
from model.core.dynamics import spring_curve, spring_tau
from model.core.spring import k_avg, k_eq, spring_force, spring_stiffness_slope


def test_k_avg_of_default_curve():
    assert k_avg(SpringCurve.sine(), 37.0) == pytest.approx(34.77, abs=0.005)


def test_k_eq_is_series_stiffness():
    assert k_eq(100.0, 100.0) == pytest.approx(50.0)
    assert k_eq(7591.8, 0.0) == 0.0


def test_table_reproduces_sine_and_is_odd():
    ang = np.linspace(0, np.pi, 181)
    tab = SpringCurve.table(ang, 37.0 * np.sin(ang))
    th = np.linspace(-3.0, 3.0, 1001)
    assert np.max(np.abs(tab.torque_at(th, 37.0) - 37.0 * np.sin(th))) < 1e-3  # PCHIP at 1 deg spacing
    assert np.allclose(tab.torque_at(-th, 0.0), -tab.torque_at(th, 0.0))
    assert k_avg(tab, 0.0) == pytest.approx(34.77, abs=0.01)


def test_table_validation():
    with pytest.raises(ParameterError, match="increase strictly"):
        SpringCurve.table([0, 0.2, 0.1], [0, 1, 2])
    with pytest.raises(ParameterError, match="zero torque at angle 0"):
        SpringCurve.table([0, 0.1, 0.2], [1, 2, 3])
    with pytest.raises(ParameterError, match="at least 3"):
        SpringCurve.table([0, 0.1], [0, 1])
    assert SpringCurve.table([10, 20, 30], [5, 9, 12], angle_unit="deg").angle[0] == 0.0


@pytest.mark.parametrize("curve", [SpringCurve.sine(),
                                   SpringCurve.table(np.linspace(0, 2, 21), 30 * np.tanh(np.linspace(0, 2, 21)))])
def test_compiled_spring_matches_numpy(curve):
    p = default_params("pendulum").replace(spring=curve).vector()
    kind, knots, coefs = curve.compiled()
    for phi in np.linspace(-2.5, 2.5, 41):
        thm = 0.7 * phi - p[14]
        ref = -0.7 * spring_force(thm, curve, 37.0, p[13])
        assert spring_tau(phi, p, kind, knots, coefs, True) == pytest.approx(ref, rel=1e-9, abs=1e-12)
        assert spring_curve(thm, kind, 37.0, knots, coefs) == pytest.approx(
            curve.torque_at(thm, 37.0), rel=1e-12, abs=1e-12)


def test_stiffness_slope_matches_finite_difference():
    c = SpringCurve.sine()
    for th in [-1.2, -0.3, -1e-8, 0.0, 1e-7, 0.05, 0.8, 1.5]:
        h = 1e-6
        fd = (spring_force(th + h, c, 37.0, 2256.3) - spring_force(th - h, c, 37.0, 2256.3)) / (2 * h)
        assert spring_stiffness_slope(th, c, 37.0, 2256.3) == pytest.approx(fd, rel=1e-6, abs=1e-6)
