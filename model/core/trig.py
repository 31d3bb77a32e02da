"""Inlinable sine and cosine for the compiled core.

The right-hand side needs five sines/cosines per evaluation, and RK4 stages form a serial
dependency chain, so the latency of library calls adds up. These kernels reduce the
argument by pi/2 (two-part Cody-Waite constants, exact for |n| < 2^20) and evaluate the
Taylor series to degree 17/18 on |r| <= pi/4, whose truncation error (< 3e-18) is below
double rounding; the result agrees with ``math.sin``/``math.cos`` to about one ulp
(checked in tests/model/core/test_trig.py). Beyond |x| = 1e5 they call the library.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["sincos", "fsin"]

_TWO_OVER_PI = 0.63661977236758134308
_PIO4 = 0.78539816339744830962
# pi/2 = _PIO2_HI + _PIO2_LO; _PIO2_HI has 33 significant bits so n * _PIO2_HI is exact
_PIO2_HI = 1.57079632673412561417e00
_PIO2_LO = 6.07710050650619224932e-11

# Taylor coefficients (-1)^k / (2k+1)! and (-1)^k / (2k)!
_S3 = -1.0 / 6.0
_S5 = 1.0 / 120.0
_S7 = -1.0 / 5040.0
_S9 = 1.0 / 362880.0
_S11 = -1.0 / 39916800.0
_S13 = 1.0 / 6227020800.0
_S15 = -1.0 / 1307674368000.0
_S17 = 1.0 / 355687428096000.0
_C4 = 1.0 / 24.0
_C6 = -1.0 / 720.0
_C8 = 1.0 / 40320.0
_C10 = -1.0 / 3628800.0
_C12 = 1.0 / 479001600.0
_C14 = -1.0 / 87178291200.0
_C16 = 1.0 / 20922789888000.0
_C18 = -1.0 / 6402373705728000.0


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _kernel(r):
    # Estrin's scheme: shorter dependency chains than Horner's, same terms
    z = r * r
    z2 = z * z
    z4 = z2 * z2
    ps = ((_S3 + _S5 * z) + z2 * (_S7 + _S9 * z)) + z4 * (
        (_S11 + _S13 * z) + z2 * (_S15 + _S17 * z))
    pc = ((_C4 + _C6 * z) + z2 * (_C8 + _C10 * z)) + z4 * (
        (_C12 + _C14 * z) + z2 * (_C16 + _C18 * z))
    return r + (r * z) * ps, (1.0 - 0.5 * z) + z2 * pc


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def sincos(x):
    """(sin x, cos x) for x in rad."""
    if abs(x) <= _PIO4:  # the common case here: no reduction
        return _kernel(x)
    if not abs(x) < 1e5:
        return math.sin(x), math.cos(x)
    n = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - n * _PIO2_HI) - n * _PIO2_LO
    s, c = _kernel(r)
    q = int(n) & 3
    if q == 0:
        return s, c
    if q == 1:
        return c, -s
    if q == 2:
        return -s, -c
    return -c, s


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def fsin(x):
    """sin x for x in rad."""
    if abs(x) <= _PIO4:
        return _kernel(x)[0]
    if not abs(x) < 1e5:
        return math.sin(x)
    n = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - n * _PIO2_HI) - n * _PIO2_LO
    s, c = _kernel(r)
    q = int(n) & 3
    if q == 0:
        return s
    if q == 1:
        return c
    if q == 2:
        return -s
    return -c
