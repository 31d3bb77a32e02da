"""Start states: velocities over a few milliseconds (model.data.starts), and the noise of
that estimate as the floors take it (NoiseSpectrum.weighted_sd)."""

import numpy as np
import pytest

from model.data.starts import (START_HALF_S, half_width, line_weights, velocity_at,
                               window_of, with_start_window)
from model.data.trials import trial_from_arrays
from model.gap.pipeline.noise import estimate


@pytest.mark.parametrize("before,after", [(0, 6), (3, 3), (2, 5), (0, 0)])
def test_line_weights_give_the_lines_value_at_the_start(before, after):
    w = line_weights(before, after)
    k = np.arange(w.size) - before
    assert w.sum() == pytest.approx(1.0)
    assert w @ (2.0 + 0.7 * k) == pytest.approx(2.0)  # exact on a line


def test_a_start_velocity_is_estimated_over_the_window_and_is_exact_on_a_ramp():
    dt = 1e-3
    t = np.arange(200) * dt
    v = 0.3 + 2.0 * t
    assert half_width(dt) == 5 and half_width(0.01) == 0
    assert velocity_at(v, 0, dt, START_HALF_S) == pytest.approx(0.3)
    assert velocity_at(v, 100, dt, START_HALF_S) == pytest.approx(v[100])
    noisy = v + np.random.default_rng(1).normal(0.0, 0.01, v.size)
    tr = trial_from_arrays(t, {"theta_rel": np.zeros(t.size), "omega_rel": noisy},
                           config="pendulum")
    # a trial starts from its first sample unless its start window says otherwise
    assert window_of(tr) == 0.0 and tr.measured_state0()[3] == noisy[0]
    wide = with_start_window(tr)
    assert window_of(wide) == START_HALF_S
    assert wide.measured_state0()[3] == pytest.approx(line_weights(0, 5) @ noisy[:6])


def test_the_start_estimates_noise_matches_the_spectrum_for_a_differentiated_encoder():
    """Blue noise (an encoder's quantisation differenced): the window's estimate has far
    less noise than one sample, and weighted_sd predicts how much."""
    rng = np.random.default_rng(2)
    dt = 1.0 / 670
    q = rng.uniform(-0.5, 0.5, 400_000) * 1.5e-3
    x = np.diff(q) / dt
    m = estimate(x, dt, column="omega_swing")
    # a record's first sample (the line's intercept over the samples after it), inside one
    for w, most in ((line_weights(0, half_width(dt)), 0.75), (line_weights(3, 3), 0.5)):
        idx = np.arange(0, x.size - w.size, 50)
        est = np.array([w @ x[i:i + w.size] for i in idx])
        assert m.weighted_sd(w) == pytest.approx(est.std(), rel=0.15)
        assert est.std() < most * x.std()
