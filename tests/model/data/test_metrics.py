import numpy as np
import pytest

from model import IpwecError, fit_percent, rmse, thd_percent
from model.data.metrics import rmse_report


def test_fit_percent_hand_cases():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 2.5)) == pytest.approx(0.0)
    # ||y - yhat|| = sqrt(4 * 0.25) = 1; ||y - mean|| = sqrt(5): fit = 100 (1 - 1/sqrt 5)
    assert fit_percent(y, y + 0.5) == pytest.approx(100 * (1 - 1 / np.sqrt(5)))
    assert fit_percent(y, -y) < 0
    assert np.isnan(fit_percent(np.ones(3), np.zeros(3)))


def test_rmse_hand_cases_and_units():
    assert rmse([0, 0, 0, 0], [1, -1, 1, -1]) == 1.0
    assert rmse([1, 2], [1, 4]) == pytest.approx(np.sqrt(2))
    val, unit = rmse_report("theta_rel", [0.0, 0.0], [np.pi / 180, -np.pi / 180])
    assert unit == "deg" and val == pytest.approx(1.0)
    assert rmse_report("omega_swing", [0.0], [1.0])[1] == "deg/s"
    with pytest.raises(IpwecError, match="shape"):
        rmse([1, 2], [1, 2, 3])


def test_thd_of_pure_and_distorted_sines():
    n, periods = 10_000, 7
    ph = 2 * np.pi * periods * np.arange(n) / n
    assert thd_percent(np.sin(ph), periods) < 1e-10
    assert thd_percent(np.sin(ph) + 0.1 * np.sin(3 * ph + 0.4), periods) == pytest.approx(10.0, rel=1e-9)
    y = 2 * np.sin(ph) + 0.3 * np.cos(2 * ph) + 0.4 * np.sin(5 * ph) + 1.5  # DC excluded
    assert thd_percent(y, periods) == pytest.approx(100 * np.hypot(0.3, 0.4) / 2, rel=1e-9)
    # harmonics above K = 10 do not count
    assert thd_percent(np.sin(ph) + 0.2 * np.sin(11 * ph), periods) < 1e-9


def test_thd_stops_below_nyquist():
    n, periods = 64, 4  # bins up to 32: harmonics 2..7 are counted, 8 is Nyquist
    ph = 2 * np.pi * periods * np.arange(n) / n
    assert thd_percent(np.sin(ph) + 0.5 * np.sin(7 * ph), periods) == pytest.approx(50.0)
