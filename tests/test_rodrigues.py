"""Rodrigues' coefficients (eq:expm) against their exact series, on every backend.

``a = sin(t)/t = sum (-1)^k t^2k / (2k+1)!`` and ``b = (1 - cos t)/t^2 = sum (-1)^k t^2k /
(2k+2)!`` are evaluated here in exact rational arithmetic at the very float ``t^2`` that
the backends form (``fractions.Fraction``; 30 terms leave a remainder below 1e-60 for
``t <= pi``): an independent computation of what :func:`pdav.so3_scalar.rodrigues_ab`
should return, to compare with in units in the last place.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from pdav import so3_scalar
from pdav.model.backends import numba_backend, numpy_backend

RNG = np.random.default_rng(2026)


def _exact(t2: float) -> tuple[Fraction, Fraction]:
    z = Fraction(t2)
    a = sum((-1) ** k * z**k / math.factorial(2 * k + 1) for k in range(30))
    b = sum((-1) ** k * z**k / math.factorial(2 * k + 2) for k in range(30))
    return a, b


def _ulps(x: float, exact: Fraction) -> float:
    return float(abs(Fraction(x) - exact) / Fraction(math.ulp(float(exact))))


def _vectors() -> np.ndarray:
    """Rotation vectors with angles from 0 to pi: log-uniform small ones (one step's angles),
    uniform ones, both sides of the switch at pi/4, and exact zero."""
    edge = math.sqrt(so3_scalar.POLY_T2)
    t = np.concatenate(
        [
            10.0 ** RNG.uniform(-9, 0, 300) * edge,
            RNG.uniform(0, math.pi, 200),
            edge * (1 + np.array([-4, -2, -1, 0, 1, 2, 4]) * 2.2e-16),
            [0.0, 1e-300, 1e-8],
        ]
    )
    d = RNG.normal(size=(t.size, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True) * t[:, None]


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_coefficients_match_the_exact_series(backend):
    u = _vectors()
    if backend == "numpy":
        a, b = numpy_backend().rodrigues_ab((u[:, 0], u[:, 1], u[:, 2]))
    else:
        ab = [numba_backend().rodrigues_ab((x, y, z)) for x, y, z in u]
        a, b = np.array([p[0] for p in ab]), np.array([p[1] for p in ab])
    t2 = u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1] + u[:, 2] * u[:, 2]  # the backends' dot
    poly = t2 < so3_scalar.POLY_T2
    assert poly.sum() > 300 and (~poly).sum() > 50
    exact = [_exact(s) for s in t2]
    err = np.array([[_ulps(a[i], ea), _ulps(b[i], eb)] for i, (ea, eb) in enumerate(exact)])
    # polynomial side: fdlibm's fit is within 2^-58 of sin(t)/t and Horner's rounding adds
    # well under an ulp; b is half a square of it (twice its relative error, plus one rounding)
    assert err[poly, 0].max() <= 1.0
    assert err[poly, 1].max() <= 2.0
    # sin side up to t = 2.5: sin, sqrt, the division and a product round once each (a); b
    # squares sh. Towards pi, a = sin(t)/t -> 0 is ill-conditioned (the rounding of t alone
    # moves it by about eps |cos t| / t), so there its error is bounded absolutely
    mid = ~poly & (t2 <= 2.5**2)
    assert mid.sum() > 50
    assert err[mid, 0].max() <= 3.0
    assert err[mid, 1].max() <= 6.0
    exact_a = np.array([float(ea) for ea, _ in exact])
    assert np.abs(a - exact_a).max() <= 2 * np.finfo(float).eps
    # at t = 0 the coefficients are exact
    zero = t2 == 0.0
    assert np.all(a[zero] == 1.0) and np.all(b[zero] == 0.5)


def test_numba_and_numpy_agree_bitwise():
    # the same source, the same operations in the same order (no contraction in either)
    u = _vectors()
    a, b = numpy_backend().rodrigues_ab((u[:, 0], u[:, 1], u[:, 2]))
    nb_ab = np.array([numba_backend().rodrigues_ab((x, y, z)) for x, y, z in u])
    assert np.array_equal(nb_ab[:, 0], a) and np.array_equal(nb_ab[:, 1], b)


def test_jax_coefficients_are_smooth_across_the_switch_and_at_zero():
    import pdav._jax  # noqa: F401

    import jax
    import jax.numpy as jnp

    from pdav.model.backends import jax_backend

    jb = jax_backend()

    def ab(u):
        return jnp.stack(jb.rodrigues_ab((u[0], u[1], u[2])))

    edge = math.sqrt(so3_scalar.POLY_T2)
    d = np.array([0.6, -0.48, 0.64])  # a unit vector
    below, above = ab(jnp.asarray(d * edge * (1 - 1e-15))), ab(jnp.asarray(d * edge * (1 + 1e-15)))
    # the two sides meet: they differ by their own rounding (a few ulp), not by a jump
    assert np.allclose(below, above, rtol=8e-16, atol=0)
    # at the switch itself: (pi/4)^2 rounds to POLY_T2, so u = (pi/4, 0, 0) sits on it
    tie = np.array([math.pi / 4, 0.0, 0.0])
    assert tie @ tie == so3_scalar.POLY_T2
    t = math.pi / 4
    jac = np.asarray(jax.jacfwd(ab)(jnp.asarray(tie)))
    assert np.isclose(jac[0, 0], (t * math.cos(t) - math.sin(t)) / t**2, rtol=1e-14)
    assert np.isclose(jac[1, 0], (t * math.sin(t) - 2 * (1 - math.cos(t))) / t**3, rtol=1e-13)
    for u in (np.zeros(3), d * edge * (1 - 1e-15), d * edge * (1 + 1e-15), d * 2.0):
        jac = np.asarray(jax.jacfwd(ab)(jnp.asarray(u)))
        assert np.all(np.isfinite(jac))
        # d a / d u = -u/3 + O(t^3), d b / d u = -u/12 + O(t^3): zero at the origin
        if not u.any():
            assert np.array_equal(jac, np.zeros((2, 3)))
    # derivative of a = sin(t)/t along d at t = 2: (t cos t - sin t)/t^2
    t = 2.0
    jac = np.asarray(jax.jacfwd(ab)(jnp.asarray(d * t)))
    assert np.isclose(jac[0] @ d, (t * math.cos(t) - math.sin(t)) / t**2, rtol=1e-14)
