import math

import numpy as np
from numba import njit

from model.core.trig import fsin, sincos


@njit(cache=True)
def _eval(x):
    s = np.empty_like(x)
    c = np.empty_like(x)
    s2 = np.empty_like(x)
    for i in range(x.size):
        s[i], c[i] = sincos(x[i])
        s2[i] = fsin(x[i])
    return s, c, s2


def test_kernels_match_the_library_to_an_ulp():
    rng = np.random.default_rng(7)
    x = np.concatenate([np.linspace(-30, 30, 200_001), rng.uniform(-1e5, 1e5, 100_000),
                        [0.0, -0.0, 1e-300, math.pi / 4, math.pi / 2, 1e6, -3e7]])
    s, c, s2 = _eval(x)
    assert np.max(np.abs(s - np.sin(x))) <= 2.3e-16
    assert np.max(np.abs(c - np.cos(x))) <= 2.3e-16
    np.testing.assert_array_equal(s, s2)
    small = np.abs(x) < 0.7
    assert np.max(np.abs(s[small] - np.sin(x[small])) / np.spacing(np.abs(np.sin(x[small])) + 1e-300)) <= 1.0


def test_kernels_pass_nan_and_inf():
    s, c, _ = _eval(np.array([np.nan, np.inf]))
    assert np.isnan(s).all() and np.isnan(c).all()
