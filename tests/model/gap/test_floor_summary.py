"""What a Where channel row says of its floor: method, source, shape, lines, spectra."""

import numpy as np

from model.gap.pipeline.where import SPECTRUM_POINTS, floor_summary


def test_a_row_names_its_floor_and_carries_compact_spectra():
    f = np.linspace(0.0, 500.0, 10001)
    p_floor = 1e-8 * (1.0 + 1.0 / np.maximum(f, 0.05))  # 1/f below 1 Hz
    p_resid = 3.0 * p_floor
    floors = [{"method": "stated", "source": "estimated", "noise_method": "power law",
               "lines_hz": [50.0, 150.0]},
              {"method": "stated", "source": "stated", "noise_method": "power law",
               "lines_hz": [50.0]}]
    out = floor_summary(floors, f, p_floor, p_resid)
    assert out["floor_method"] == "stated"
    assert out["floor_source"] == "estimated+stated"
    assert out["noise_shape"] == "power law" and out["mains_lines_hz"] == [50.0, 150.0]
    spec = out["spectrum"]
    assert 0 < len(spec["f_hz"]) <= SPECTRUM_POINTS
    assert np.all(np.diff(spec["f_hz"]) > 0) and spec["f_hz"][-1] < 500.0
    # each point is the mean over its bin: the 1/f rise at low frequency is kept
    assert spec["floor_psd"][0] > 10 * spec["floor_psd"][-1]
    assert np.allclose(np.array(spec["residual_psd"]) / np.array(spec["floor_psd"]), 3.0)
