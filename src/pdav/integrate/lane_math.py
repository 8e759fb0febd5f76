"""``exp`` for the SIMD lanes: branch-free arithmetic that LLVM's loop vectorizer packs.

The lanes' model (:func:`pdav.integrate.compiled.lane_primitives`) must not call a library
function inside the lanes' loop: without a vector math library (Numba's SVML needs a
patched LLVM, which the PyPI wheels are not), a call to ``exp`` is made once per lane, and
the sampled loop's actuator lag takes 12 of them per RKMK4 step. Written by hand because no
library offers a Numba-inlinable vector ``exp``: the classic Cody-Waite reduction
``x = n ln 2 + r``, ``|r| <= ln 2 / 2``, a degree-13 Taylor polynomial in ``r`` (remainder
below 5e-18 relative), and ``2^n`` built in the exponent bits. Its error against the C
library's ``exp`` is at most 2 ulp over ``[-708, 709.78]`` (``tests/test_lane_math.py``).

Below ``-708`` it returns 0 (the true value is below 3.4e-308), above 709.78 ``inf``; NaN
stays NaN.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Callable
from typing import Any

__all__ = ["lane_exp"]

_LOG2E = 1.4426950408889634
# ln 2 split so that n * _LN2_HI is exact for |n| < 2^11 (fdlibm's constants)
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
# 1.5 * 2^52: adding it rounds to an integer, which then sits in the low bits of the sum
_SHIFT = 6755399441055744.0
_LO, _HI = -708.0, 709.78  # exp(709.78) < DBL_MAX
#: Taylor coefficients 1/k!, k = 13 .. 0 (Horner order)
_TAYLOR = tuple(1.0 / math.factorial(k) for k in range(13, -1, -1))


@functools.cache
def lane_exp() -> Callable[[float], float]:
    """The compiled ``exp(x)`` (float64), inlined into its callers."""
    import numba as nb
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    from pdav.model.backends import numba_options

    # bit casts: Numba has none for scalars, LLVM's bitcast is free and vectorizes
    @intrinsic
    def as_bits(typingctx: Any, x: Any) -> Any:
        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.IntType(64))

        return types.int64(types.float64), codegen

    @intrinsic
    def from_bits(typingctx: Any, n: Any) -> Any:
        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.DoubleType())

        return types.float64(types.int64), codegen

    c = _TAYLOR
    shift_bits = struct.unpack("<q", struct.pack("<d", _SHIFT))[0]

    @nb.njit(**numba_options())
    def exp(x):
        # NaN fails both comparisons and flows through the arithmetic
        xc = _LO if x < _LO else x
        xc = _HI if xc > _HI else xc
        k = xc * _LOG2E + _SHIFT
        n = k - _SHIFT  # round(x / ln 2), exact
        r = (xc - n * _LN2_HI) - n * _LN2_LO
        p = c[0]
        p = p * r + c[1]
        p = p * r + c[2]
        p = p * r + c[3]
        p = p * r + c[4]
        p = p * r + c[5]
        p = p * r + c[6]
        p = p * r + c[7]
        p = p * r + c[8]
        p = p * r + c[9]
        p = p * r + c[10]
        p = p * r + c[11]
        p = p * r + c[12]
        p = p * r + c[13]
        # 2^(n - 1) (n - 1 + 1023 stays in the normal exponents 1..2046), then p 2 (exact)
        scale = from_bits((as_bits(k) - shift_bits + 1022) << 52)
        y = (p * 2.0) * scale
        y = 0.0 if x < _LO else y
        return math.inf if x > _HI else y

    return exp
