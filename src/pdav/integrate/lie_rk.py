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
from typing import Any

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax
import jax.numpy as jnp
from jax import Array

from pdav import so3

__all__ = ["rkmk4_step"]

#: ``f(t, R, omega) -> (omega_dot, aux)``; ``aux`` is any pytree, reported at the step start.
VectorField = Callable[[Array, Array, Array], tuple[Array, object]]


def rkmk4_step(f: VectorField, t: Array, R: Array, w: Any, h: Array, *, rate: Callable | None = None):
    """One RKMK4 step of ``R_dot = R S(omega)``, ``w_dot = f``; returns ``(R1, w1, aux)``.

    ``w`` is the body rate ``omega``, or with ``rate`` any pytree of arrays that holds it
    (``omega = rate(w)``): the states that ride along (the margins' filter state beside the
    rate) advance by the same classical RK4 stages, so there is one RKMK4 for both.
    """
    body = (lambda y: y) if rate is None else rate

    def axpy(a, x, y):  # x + a y, leaf by leaf
        return jax.tree_util.tree_map(lambda xi, yi: xi + a * yi, x, y)

    k1w, aux = f(t, R, w)
    k1u = body(w)

    # stages 2-4 in one lax.scan: XLA then compiles the vector field (the controller and
    # the reference inside it) twice instead of four times, and every JAX program built
    # on this step (monodromy, the sampled map's Jacobian, flows) compiles in about half
    # the time. Each stage does the unrolled one's operations (c h with c = 1/2, 1/2, 1);
    # XLA fuses the rolled loop differently, so results move by a few ulps (test_batch)
    def stage(k, c):
        ku, kw = k
        ui = (c * h) * ku
        wi = axpy(c * h, w, kw)
        kiw, _ = f(t + c * h, so3.times_expm(R, ui), wi)
        kiu = so3.dexpinv(ui, body(wi))
        return (kiu, kiw), (kiu, kiw)

    # the coefficients in the state's precision: a float32 run stays float32 (bench_gpu)
    cs = jnp.asarray([0.5, 0.5, 1.0], dtype=jnp.result_type(k1u))
    _, (ku, kw) = jax.lax.scan(stage, (k1u, k1w), cs)
    k2u, k3u, k4u = ku[0], ku[1], ku[2]
    k2w, k3w, k4w = (jax.tree_util.tree_map(lambda x, j=j: x[j], kw) for j in range(3))
    u = (h / 6.0) * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
    w1 = jax.tree_util.tree_map(
        lambda x, a, b, c, d: x + (h / 6.0) * (a + 2.0 * b + 2.0 * c + d), w, k1w, k2w, k3w, k4w
    )
    return so3.times_expm(R, u), w1, aux
