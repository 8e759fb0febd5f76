"""Geometry of SO(3) and S^2: the hat map S, Rodrigues' exponential, log, Euler 3-1-3.

Every function here is pure, jit-able and vmap-able (it acts on the trailing axes, so
leading batch axes broadcast). Small products are written out component by component
instead of calling ``jnp.dot``/``jnp.cross``: on the CPU, XLA fuses elementwise code into
one loop body, whereas each 3x3 ``dot`` becomes a separate library call whose overhead
dominates a closed-loop right-hand side evaluated millions of times.

Conventions (docs/design.md item 13): ``R`` maps body to inertial, ``q = R e3``, the hat map is
the paper's ``S`` (appendix, eq. iso), Euler angles are 3-1-3 with
``R = Rz(phi) Rx(theta) Rz(psi)``.
"""

from __future__ import annotations

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax.numpy as jnp
from jax import Array

from pdav import so3_array

__all__ = [
    "hat",
    "vee",
    "cross",
    "dot",
    "matvec",
    "matTvec",
    "matmul",
    "expm_so3",
    "expm_minus_eye",
    "rodrigues_coefficients",
    "times_expm",
    "logm_so3",
    "rot_x",
    "rot_z",
    "euler313",
    "euler313_rates",
    "orthogonality_error",
    "sphere_distance",
    "dexpinv",
]


def hat(r: Array) -> Array:
    """The paper's cross-product map ``S(r)`` (eq. iso): ``S(r) v = r x v``."""
    r = jnp.asarray(r)
    z = jnp.zeros_like(r[..., 0])
    r1, r2, r3 = r[..., 0], r[..., 1], r[..., 2]
    return jnp.stack(
        [
            jnp.stack([z, -r3, r2], axis=-1),
            jnp.stack([r3, z, -r1], axis=-1),
            jnp.stack([-r2, r1, z], axis=-1),
        ],
        axis=-2,
    )


def vee(m: Array) -> Array:
    """Inverse of :func:`hat` (``S^{-1}``), using the skew part of ``m``."""
    m = jnp.asarray(m)
    return 0.5 * jnp.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def cross(a: Array, b: Array) -> Array:
    """``a x b`` written out (fuses under XLA, unlike ``jnp.cross`` in a tight loop)."""
    a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2]
    b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2]
    return jnp.stack([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1], axis=-1)


def dot(a: Array, b: Array) -> Array:
    """Euclidean inner product over the last axis."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def matvec(m: Array, v: Array) -> Array:
    """``m @ v`` for 3x3 ``m`` (batched)."""
    return m[..., :, 0] * v[..., None, 0] + m[..., :, 1] * v[..., None, 1] + m[..., :, 2] * v[..., None, 2]


def matTvec(m: Array, v: Array) -> Array:
    """``m.T @ v`` for 3x3 ``m`` (batched)."""
    return m[..., 0, :] * v[..., 0, None] + m[..., 1, :] * v[..., 1, None] + m[..., 2, :] * v[..., 2, None]


matmul = so3_array.matmul  # ``a @ b`` for 3x3 matrices (batched), written out for fusion


def rodrigues_coefficients(u: Array) -> tuple[Array, Array]:
    """``a = sin(t)/t`` and ``b = (1 - cos t)/t^2`` for ``t = |u|`` (eq:expm).

    Below ``t = pi/4`` both come from fdlibm's minimax polynomial in ``t^2``, above it from
    ``sin`` (:func:`pdav.so3_scalar.rodrigues_ab`): the map and its derivatives stay finite
    at ``u = 0``.
    """
    return so3_array.rodrigues_coefficients(u, jnp)


def expm_minus_eye(u: Array) -> Array:
    """``exp(S(u)) - I`` by Rodrigues (eq:expm), without forming the identity."""
    return so3_array.expm_minus_eye(u, jnp)


def expm_so3(u: Array) -> Array:
    """Rodrigues' formula ``exp(S(u))`` for a rotation vector ``u`` (rad, eq:expm).

    The paper writes ``exp(eps S(xi)) = I + S(xi) sin eps + S(xi)^2 (1 - cos eps)`` for a
    unit ``xi``; for ``u = eps xi`` this is the same map.
    """
    return so3_array.expm_so3(u, jnp)


def times_expm(R: Array, u: Array) -> Array:
    """``R exp(S(u))`` formed as ``R + R (exp(S(u)) - I)``.

    The small increment is kept apart from the identity, so one integration step adds the
    rounding of one addition to ``R``; with the plain product, 10^6 steps drift an order
    of magnitude further from SO(3).
    """
    return R + matmul(R, expm_minus_eye(u))


def logm_so3(r: Array) -> Array:
    """Rotation vector ``u`` with ``expm_so3(u) = r`` and ``|u| <= pi``.

    Near ``pi`` the skew part vanishes, so the axis is read from the symmetric part
    (``R + R^T = 2 I + 2 (1 - cos t) k k^T`` for unit axis ``k``) instead.
    """
    r = jnp.asarray(r)
    c = jnp.clip(0.5 * (r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2] - 1.0), -1.0, 1.0)
    w = vee(r)  # = sin(t) k
    s = jnp.sqrt(dot(w, w))
    t = jnp.arctan2(s, c)  # well conditioned at 0 and pi, unlike arccos(c)
    small = t < 1e-6
    near_pi = t > jnp.pi - 1e-3
    scale = jnp.where(small, 1.0 + t * t / 6.0, t / jnp.where(small, 1.0, s))
    generic = scale[..., None] * w
    # axis from the symmetric part, sign fixed by the skew part
    sym = 0.5 * (r + jnp.swapaxes(r, -1, -2))
    kk = (sym - c[..., None, None] * jnp.eye(3)) / jnp.maximum(1.0 - c, 1e-300)[..., None, None]
    diag = jnp.stack([kk[..., 0, 0], kk[..., 1, 1], kk[..., 2, 2]], axis=-1)
    i = jnp.argmax(diag, axis=-1)
    col = jnp.take_along_axis(kk, i[..., None, None], axis=-1)[..., 0]
    axis = col / jnp.sqrt(jnp.maximum(jnp.take_along_axis(diag, i[..., None], axis=-1), 1e-300))
    sign = jnp.where(dot(axis, w) < 0.0, -1.0, 1.0)
    return jnp.where(near_pi[..., None], (sign * t)[..., None] * axis, generic)


def rot_x(angle: Array) -> Array:
    """Rotation by ``angle`` (rad) about ``E1``."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([o, z, z], -1), jnp.stack([z, c, -s], -1), jnp.stack([z, s, c], -1)], -2)


def rot_z(angle: Array) -> Array:
    """Rotation by ``angle`` (rad) about ``E3``."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2)


def euler313(r: Array) -> Array:
    """Euler 3-1-3 angles ``(phi, theta, psi)`` (rad) with ``R = Rz(phi) Rx(theta) Rz(psi)``.

    ``theta = arccos(R33)`` in ``[0, pi]``; ``phi`` and ``psi`` are undefined where
    ``sin(theta) = 0`` (the pointing axis along ``E3``) and returned as ``atan2(0, 0)``.
    """
    return so3_array.euler313(r, jnp)  # NumPy in and out: so3_array.euler313(r, numpy)


def euler313_rates(angles: Array, omega: Array) -> Array:
    """Euler 3-1-3 rates ``(phi_dot, theta_dot, psi_dot)`` from the body rate (eq:omegaeuler).

    Units: rad/s. ``phi_dot`` and ``psi_dot`` divide by ``sin(theta)`` and are not finite
    when the pointing axis is along ``E3``; the paper notes the same.
    """
    return so3_array.euler313_rates(angles, omega, jnp)


def orthogonality_error(r: Array) -> Array:
    """Frobenius norm of ``R^T R - I`` (the SO(3) drift of a numerical ``R``)."""
    return so3_array.orthogonality_error(r, jnp)


def sphere_distance(q1: Array, q2: Array) -> Array:
    """Geodesic (great-circle) distance on ``S^2`` in rad, accurate also near 0 and pi."""
    return jnp.arctan2(jnp.linalg.norm(cross(q1, q2), axis=-1), dot(q1, q2))


def dexpinv(u: Array, v: Array) -> Array:
    """Inverse of the right-trivialised derivative of exp, truncated for RKMK4.

    For ``R(t) = R0 exp(S(u(t)))`` with body rate ``omega``, ``u_dot = dexp_{-u}^{-1}(omega)
    = omega + u x omega / 2 + u x (u x omega) / 12 + O(|u|^4)``. Munthe-Kaas' RKMK of order
    4 needs the series only to second order in ``u`` (``u = O(h)``), which is what we keep.
    """
    uv = cross(u, v)
    return v + 0.5 * uv + cross(u, uv) / 12.0
