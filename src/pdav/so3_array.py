"""The array geometry of :mod:`pdav.so3` written once over an array namespace ``xp``.

:mod:`pdav.so3` evaluates these with ``xp = jax.numpy`` (jit-able, differentiable); callers
that want NumPy in and out pass ``xp = numpy``. This module imports no JAX, so the NumPy
paths (``pdav simulate``: initial state, Euler angles, SO(3) drift) run without the 1-1.5 s
that importing JAX takes on a small machine. Rodrigues' formula (eq:expm) itself is
:mod:`pdav.so3_scalar`, rebound to ``xp``'s primitives by :func:`pdav._rebind.build_backend`.

Conventions as in :mod:`pdav.so3`: ``R`` body to inertial, Euler 3-1-3 with
``R = Rz(phi) Rx(theta) Rz(psi)``; functions act on the trailing axes (leading axes broadcast).
"""

from __future__ import annotations

import functools
from typing import Any, cast

import numpy as np

from pdav._backend_types import So3Backend

__all__ = [
    "matmul",
    "expm_minus_eye",
    "expm_so3",
    "rodrigues_coefficients",
    "euler313",
    "euler313_rates",
    "orthogonality_error",
]


def matmul(a: Any, b: Any) -> Any:
    """``a @ b`` for 3x3 matrices (batched), written out for fusion under XLA."""
    return (
        a[..., :, 0, None] * b[..., None, 0, :]
        + a[..., :, 1, None] * b[..., None, 1, :]
        + a[..., :, 2, None] * b[..., None, 2, :]
    )


@functools.cache
def _scalar(numpy: bool) -> So3Backend:
    """:mod:`pdav.so3_scalar` over NumPy or ``jnp`` primitives (Rodrigues is written there once)."""
    from pdav import so3_scalar
    from pdav._rebind import build_backend, jax_primitives, numpy_primitives

    return cast(So3Backend, build_backend(so3_scalar, numpy_primitives() if numpy else jax_primitives()))


def _vec(v: Any, xp: Any) -> tuple:
    v = xp.asarray(v)
    if not xp.issubdtype(v.dtype, xp.floating):  # integers to float64; float32 stays
        v = v.astype(float)
    return (v[..., 0], v[..., 1], v[..., 2])


def _mat(t: tuple, xp: Any) -> Any:
    a = xp.stack(xp.broadcast_arrays(*t), axis=-1)
    return a.reshape(a.shape[:-1] + (3, 3))


def rodrigues_coefficients(u: Any, xp: Any = np) -> tuple[Any, Any]:
    """``a = sin(t)/t`` and ``b = (1 - cos t)/t^2`` for ``t = |u|`` (eq:expm): a polynomial in
    ``t^2`` below ``t = pi/4``, ``sin`` above (:func:`pdav.so3_scalar.rodrigues_ab`)."""
    return _scalar(xp is np).rodrigues_ab(_vec(u, xp))


def expm_minus_eye(u: Any, xp: Any = np) -> Any:
    """``exp(S(u)) - I`` by Rodrigues (eq:expm), without forming the identity."""
    return _mat(_scalar(xp is np).expm_minus_eye(_vec(u, xp)), xp)


def expm_so3(u: Any, xp: Any = np) -> Any:
    """Rodrigues' formula ``exp(S(u))`` for a rotation vector ``u`` (rad, eq:expm)."""
    u = xp.asarray(u)
    return xp.eye(3, dtype=u.dtype) + expm_minus_eye(u, xp)


def euler313(r: Any, xp: Any = np) -> Any:
    """Euler 3-1-3 angles ``(phi, theta, psi)`` (rad) with ``R = Rz(phi) Rx(theta) Rz(psi)``.

    ``theta = arccos(R33)`` in ``[0, pi]``; ``phi`` and ``psi`` are undefined where
    ``sin(theta) = 0`` (the pointing axis along ``E3``) and returned as ``atan2(0, 0)``.
    """
    theta = xp.arccos(xp.clip(r[..., 2, 2], -1.0, 1.0))
    phi = xp.arctan2(r[..., 0, 2], -r[..., 1, 2])
    psi = xp.arctan2(r[..., 2, 0], r[..., 2, 1])
    return xp.stack([phi, theta, psi], axis=-1)


def euler313_rates(angles: Any, omega: Any, xp: Any = np) -> Any:
    """Euler 3-1-3 rates ``(phi_dot, theta_dot, psi_dot)`` from the body rate (eq:omegaeuler).

    Units: rad/s. ``phi_dot`` and ``psi_dot`` divide by ``sin(theta)`` and are not finite
    when the pointing axis is along ``E3``; the paper notes the same.
    """
    theta, psi = angles[..., 1], angles[..., 2]
    w1, w2, w3 = omega[..., 0], omega[..., 1], omega[..., 2]
    sp, cp = xp.sin(psi), xp.cos(psi)
    st, ct = xp.sin(theta), xp.cos(theta)
    phi_dot = (sp * w1 + cp * w2) / st
    theta_dot = cp * w1 - sp * w2
    psi_dot = -ct * phi_dot + w3
    return xp.stack([phi_dot, theta_dot, psi_dot], axis=-1)


def orthogonality_error(r: Any, xp: Any = np) -> Any:
    """Frobenius norm of ``R^T R - I`` (the SO(3) drift of a numerical ``R``)."""
    g = matmul(xp.swapaxes(r, -1, -2), r) - xp.eye(3)
    return xp.sqrt(xp.sum(g * g, axis=(-2, -1)))
