"""tanh in float32 as arithmetic alone, so that LLVM vectorizes the loops that call it.

numba has no vector ``tanh`` or ``exp`` without Intel's SVML: ``math.tanh`` is one libm call per
element (~4 ns, against ~1 ns here). This is Eigen's ``generic_fast_tanh_float``: a 13/6 rational
function (odd numerator, even denominator) with its input clamped at ±7.9, where tanh rounds to ±1
in float32; within 3.9e-7 of tanh. The denominator is at least 4.9e-3, so callers compile it with
``error_model="numpy"`` (numba's divide-by-zero check would stop vectorization).
"""

from __future__ import annotations

import numba
import numpy as np

_F = np.float32
_CLAMP = _F(7.90531110763549805)
_A1, _A3, _A5 = _F(4.89352455891786e-03), _F(6.37261928875436e-04), _F(1.48572235717979e-05)
_A7, _A9 = _F(5.12229709037114e-08), _F(-8.60467152213735e-11)
_A11, _A13 = _F(2.00018790482477e-13), _F(-2.76076847742355e-16)
_B0, _B2 = _F(4.89352518554385e-03), _F(2.26843463243900e-03)
_B4, _B6 = _F(1.18534705686654e-04), _F(1.19825839466702e-06)


@numba.njit(cache=True, inline="always", error_model="numpy")
def rational_tanh(a: float) -> float:
    """tanh of a float32 ``a`` (a NaN stays NaN)."""
    # min and max, not conditional expressions: inlined into a caller through an overload those leave
    # control flow numba's IR inliner warns about; LLVM vectorizes either (a NaN passes through both)
    x = min(max(a, -_CLAMP), _CLAMP)
    x2 = x * x
    p = x2 * _A13 + _A11
    p = p * x2 + _A9
    p = p * x2 + _A7
    p = p * x2 + _A5
    p = p * x2 + _A3
    p = p * x2 + _A1
    q = x2 * _B6 + _B4
    q = q * x2 + _B2
    q = q * x2 + _B0
    return x * p / q
