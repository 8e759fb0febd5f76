"""``exp`` for pdav's Numba builds: branch-free arithmetic that LLVM's loop vectorizer packs.

The SIMD lanes (:mod:`pdav.integrate.lanes_source`, :mod:`pdav.integrate.sampled_lanes_source`)
must not call a library function inside their loops: without a vector math library
(Numba's SVML needs a patched LLVM, which the PyPI wheels are not), a call to ``exp`` is
made once per lane, and the sampled loop's actuator lag takes 12 of them per RKMK4 step.
Every Numba build of the model uses this one (:func:`pdav.model.backends.compiled_exp`),
so that the lanes and the one-run loops do the same arithmetic and agree bit for bit.
Written by hand because no library offers a Numba-inlinable vector ``exp``: the classic
Cody-Waite reduction ``x = n ln 2 + r``, ``|r| <= ln 2 / 2``, a degree-13 Taylor polynomial
in ``r`` (remainder below 5e-18 relative; Estrin's scheme, so that a one-run loop waits on
a chain of 8 operations, not 26), and ``2^n`` built in the exponent bits. Its
error against the C library's ``exp`` is at most 2 ulp over ``[-708, 709.78]`` (1 ulp
measured, ``tests/test_sampled_lanes.py``).

Below ``-708`` it returns 0 (the true value is below 3.4e-308), above 709.78 ``inf``; NaN
stays NaN.
"""

from __future__ import annotations

import math
import struct

__all__ = ["exp", "VECTOR_EXP_FLOPS"]

_LOG2E = 1.4426950408889634
# ln 2 split so that n * _LN2_HI is exact for |n| < 2^11 (fdlibm's constants)
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
# 1.5 * 2^52: adding it rounds to an integer, which then sits in the low bits of the sum
_SHIFT = 6755399441055744.0
_SHIFT_BITS = struct.unpack("<q", struct.pack("<d", _SHIFT))[0]
_LO, _HI = -708.0, 709.78  # exp(709.78) < DBL_MAX
#: Taylor coefficients a_k = 1/k!, k = 0 .. 13
_A = tuple(1.0 / math.factorial(k) for k in range(14))
#: floating-point operations of one call: 4 comparisons, the reduction's 7, the polynomial's
#: 28, the scaling's 2 (benchmarks/count_flops.py counts the lanes' steps with it)
VECTOR_EXP_FLOPS = 41


def as_bits(x):  # rebound: the bits of a float64 as an int64 (LLVM bitcast)
    raise NotImplementedError


def from_bits(n):  # rebound: an int64's bits as a float64
    raise NotImplementedError


def exp(x):
    """``e^x`` (float64), written for Numba: compiled by
    :func:`pdav.model.backends.compiled_exp` with ``as_bits``/``from_bits`` bound."""
    # NaN fails both comparisons and flows through the arithmetic
    xc = _LO if x < _LO else x
    xc = _HI if xc > _HI else xc
    k = xc * _LOG2E + _SHIFT
    n = k - _SHIFT  # round(x / ln 2), exact
    r = (xc - n * _LN2_HI) - n * _LN2_LO
    # 1 + r + r^2 (a2 + a3 r + ... + a13 r^11), the tail by Estrin's scheme: a chain of 8
    # operations instead of Horner's 26 (the one-run loops wait on it), the large terms
    # added last (1 ulp measured, as Horner's)
    r2 = r * r
    r4 = r2 * r2
    r8 = r4 * r4
    s0 = (_A[2] + _A[3] * r) + (_A[4] + _A[5] * r) * r2
    s1 = (_A[6] + _A[7] * r) + (_A[8] + _A[9] * r) * r2
    s2 = (_A[10] + _A[11] * r) + (_A[12] + _A[13] * r) * r2
    p = 1.0 + (r + r2 * ((s0 + s1 * r4) + s2 * r8))
    # 2^(n - 1) (n - 1 + 1023 stays in the normal exponents 1..2046), then p 2 (exact)
    scale = from_bits((as_bits(k) - _SHIFT_BITS + 1022) << 52)
    y = (p * 2.0) * scale
    y = 0.0 if x < _LO else y
    return math.inf if x > _HI else y
