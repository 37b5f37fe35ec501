"""Sine and cosine in plain arithmetic, so that Numba can run them in SIMD lanes.

The vector environment spends most of its time on the four sines and cosines of
every evaluation of the equations; libm's are function calls, which stop LLVM's
loop vectorizer. This is Cephes' ``sin``/``cos`` (S. L. Moshier): reduction by
pi/2 in three parts (Cody and Waite), then minimax polynomials on
[-pi/4, pi/4]; branch-free, so it vectorizes. Within 1 ulp of libm for
``|x| < 1e5`` (tests/test_sincos.py); the environment's angles stay within 4 pi.
"""
from __future__ import annotations

import math

_TWO_OVER_PI = 0.63661977236758134308
# pi/2 in three parts, the first two with trailing zero bits, so that k * part is exact.
_PIO2_1 = 2.0 * 7.85398125648498535156e-1
_PIO2_2 = 2.0 * 3.77489470793079817668e-8
_PIO2_3 = 2.0 * 2.69515142907905952645e-15


def sincos(x: float) -> tuple[float, float]:
    """``(sin x, cos x)``; NaN for a non-finite ``x``."""
    finite = math.isfinite(x)
    k = math.floor((x if finite else 0.0) * _TWO_OVER_PI + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    sin_r = r + r * z * (((((1.58962301576546568060e-10 * z - 2.50507477628578072866e-8) * z
                              + 2.75573136213857245213e-6) * z - 1.98412698295895385996e-4) * z
                            + 8.33333333332211858878e-3) * z - 1.66666666666666307295e-1)
    cos_r = 1.0 - 0.5 * z + z * z * (((((-1.13585365213876817300e-11 * z + 2.08757008419747316778e-9) * z
                                         - 2.75573141792967388112e-7) * z + 2.48015872888517045348e-5) * z
                                       - 1.38888888888730564116e-3) * z + 4.16666666666665929218e-2)
    quadrant = k - 4.0 * math.floor(0.25 * k)  # 0, 1, 2 or 3
    swap = quadrant == 1.0 or quadrant == 3.0
    sine = cos_r if swap else sin_r
    cosine = sin_r if swap else cos_r
    if quadrant >= 2.0:
        sine = -sine
    if quadrant == 1.0 or quadrant == 2.0:
        cosine = -cosine
    if not finite:
        sine = cosine = math.nan
    return sine, cosine
