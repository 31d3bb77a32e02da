"""The excitation sets of the gap matrix (model.data.excitation)."""

import numpy as np
import pytest

from model.core.errors import ConfigError
from model.core.params import default_params
from model.data.bench import DEFAULT_RMS, TRIAL_NAMES, protocol_inputs
from model.data.excitation import SINE_BAND, protocol_set


def _rms(u):
    return float(np.sqrt(np.mean(np.asarray(u) ** 2)))


@pytest.mark.parametrize("kind", ["multisine", "band_noise", "sines"])
@pytest.mark.parametrize("rate", [200.0, 2000.0])
def test_lengths_rates_and_names(kind, rate):
    sets = protocol_set("swing", kind=kind, rate_hz=rate, duration=120.0, seed=3)
    assert [name for name, _, _ in sets] == list(TRIAL_NAMES)
    for _, inputs, meta in sets:
        assert set(inputs) == {"tau_swing"}
        assert inputs["tau_swing"].size == int(round(120.0 * rate))
        assert meta["excitation"] == kind


@pytest.mark.parametrize("kind", ["multisine", "band_noise", "sines"])
def test_level_scales_the_rms(kind):
    one = protocol_set("swing", kind=kind, level=1.0, duration=150.0, rate_hz=500.0)
    two = protocol_set("swing", kind=kind, level=2.0, duration=150.0, rate_hz=500.0)
    half = protocol_set("swing", kind=kind, level=0.5, duration=150.0, rate_hz=500.0)
    for (_, a, _), (_, b, mb), (_, c, _) in zip(one, two, half):
        assert _rms(b["tau_swing"]) == pytest.approx(2.0 * _rms(a["tau_swing"]), rel=1e-9)
        assert _rms(c["tau_swing"]) == pytest.approx(0.5 * _rms(a["tau_swing"]), rel=1e-9)
    # noise and sines hit the protocol RMS exactly; a multisine over 2.5 periods nearly,
    # times the protocol's copy gains 1, 1, 5:4, 3:4
    gains = [1.0, 1.0, 1.25, 0.75] if kind == "multisine" else [1.0] * 4
    for (_, b, mb), g in zip(two, gains):
        tol = 0.05 if kind == "multisine" else 1e-6
        want = 2.0 * g * DEFAULT_RMS["tau_swing"]
        assert _rms(b["tau_swing"]) == pytest.approx(want, rel=tol)
        assert float(mb["level_tau_swing"]) == pytest.approx(2.0 * g, rel=max(tol, 1e-3))


def test_multisine_period_metadata_and_recipe():
    sets = protocol_set("swing", kind="multisine", duration=900.0, rate_hz=200.0)
    for _, inputs, meta in sets:
        period = float(meta["period_s"])
        assert period == 300.0 and inputs["tau_swing"].size / 200.0 / period >= 2.5
        u = inputs["tau_swing"]
        m = int(period * 200)
        np.testing.assert_allclose(u[m:2 * m], u[:m], atol=1e-12)  # periodic
    (_, a, _), (_, b, _), (_, a5, _), (_, b3, _) = sets
    np.testing.assert_allclose(a5["tau_swing"], 1.25 * a["tau_swing"])
    np.testing.assert_allclose(b3["tau_swing"], 0.75 * b["tau_swing"])
    short = protocol_set("swing", kind="multisine", duration=120.0)
    assert all(float(m["period_s"]) == 48.0 for _, _, m in short)  # 2.5 periods of 48 s
    for kind in ("band_noise", "sines"):
        assert all("period_s" not in m for _, _, m in protocol_set("swing", kind=kind,
                                                                    duration=120.0))


def test_protocol_kind_is_protocol_inputs_at_1khz():
    a = protocol_set("swing", kind="protocol", duration=100.0, seed=4)
    b = protocol_inputs("swing", duration=100.0, seed=4)
    for (n1, i1, m1), (n2, i2, _) in zip(a, b):
        assert n1 == n2 and m1["period_s"] == "40"
        np.testing.assert_array_equal(i1["tau_swing"], i2["tau_swing"])
    # at another rate: the same signals generated at that rate
    c = protocol_set("swing", kind="protocol", duration=100.0, seed=4, rate_hz=500.0)
    np.testing.assert_allclose(c[0][1]["tau_swing"], b[0][1]["tau_swing"][::2], atol=1e-9)


def test_sines_are_two_or_three_distinct_frequencies_in_band():
    sets = protocol_set("pendulum", kind="sines", duration=200.0, rate_hz=200.0, seed=5)
    seen = set()
    for _, inputs, meta in sets:
        freqs = [float(x) for x in meta["signal"].split("tau_gen ")[1].split(" Hz")[0]
                 .split(" + ")]
        assert 2 <= len(freqs) <= 3 and len(set(freqs)) == len(freqs)
        assert all(SINE_BAND[0] <= f <= SINE_BAND[1] for f in freqs)
        seen.add(tuple(freqs))
        u = inputs["tau_gen"]
        spec = np.abs(np.fft.rfft(u))
        f = np.fft.rfftfreq(u.size, 1 / 200.0)
        top = f[np.argsort(spec)[-1]]
        assert min(abs(top - x) for x in freqs) < 0.02
    assert len(seen) == 4  # each trial its own sines


@pytest.mark.parametrize("kind", ["multisine", "band_noise", "sines"])
def test_generator_keeps_the_spring_within_45_deg(kind):
    from model.sim.simulate import simulate

    truth = default_params("pendulum")
    sets = protocol_set("pendulum", kind=kind, level=2.0, duration=120.0, rate_hz=200.0)
    for _, inputs, meta in sets:
        r = simulate("pendulum", truth, tau_gen=inputs["tau_gen"], dt=1 / 200.0)
        thm = truth["N_2"] * r.theta_rel - truth["theta_s"]
        assert np.max(np.abs(thm)) < np.deg2rad(45.0)
        assert float(meta["level_tau_gen"]) <= 2.0 + 1e-9


def test_bad_arguments_are_refused():
    for kw, word in (({"kind": "chirp"}, "kind"), ({"level": 0.0}, "level"),
                     ({"duration": -1.0}, "duration"), ({"rate_hz": 4.0}, "rate_hz")):
        with pytest.raises(ConfigError, match=word):
            protocol_set("swing", **kw)
