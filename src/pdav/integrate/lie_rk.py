"""Fixed-step Runge-Kutta-Munthe-Kaas method of order 4 (RKMK4) on SO(3) x R^3.

The attitude is advanced as ``R_{n+1} = R_n exp(S(u))`` with ``u`` from classical RK4
applied to the local coordinates ``u`` of ``R = R_n exp(S(u))``, whose equation is
``u_dot = dexp_{-u}^{-1}(omega)`` (:func:`pdav.so3.dexpinv`). Every update of ``R`` is a
product of rotations (Rodrigues), so ``R`` stays on SO(3) to rounding without any
re-projection; the drift grows like ``sqrt(steps) * 1e-16``.

The method is written by hand because no JAX library integrates on matrix Lie groups
(diffrax works on vector spaces; it serves as the adaptive reference in :mod:`.adaptive`).
A negative step integrates backward in time.
"""

from __future__ import annotations

from collections.abc import Callable

import pdav._jax  # noqa: F401  (float64 before any JAX use)

from jax import Array

from pdav import so3

__all__ = ["rkmk4_step"]

#: ``f(t, R, omega) -> (omega_dot, aux)``; ``aux`` is any pytree, reported at the step start.
VectorField = Callable[[Array, Array, Array], tuple[Array, object]]


def rkmk4_step(f: VectorField, t: Array, R: Array, w: Array, h: Array):
    """One RKMK4 step of ``R_dot = R S(w)``, ``w_dot = f``; returns ``(R1, w1, aux)``."""
    k1w, aux = f(t, R, w)
    k1u = w
    u2 = 0.5 * h * k1u
    w2 = w + 0.5 * h * k1w
    k2w, _ = f(t + 0.5 * h, so3.times_expm(R, u2), w2)
    k2u = so3.dexpinv(u2, w2)
    u3 = 0.5 * h * k2u
    w3 = w + 0.5 * h * k2w
    k3w, _ = f(t + 0.5 * h, so3.times_expm(R, u3), w3)
    k3u = so3.dexpinv(u3, w3)
    u4 = h * k3u
    w4 = w + h * k3w
    k4w, _ = f(t + h, so3.times_expm(R, u4), w4)
    k4u = so3.dexpinv(u4, w4)
    u = (h / 6.0) * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
    w1 = w + (h / 6.0) * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
    return so3.times_expm(R, u), w1, aux
