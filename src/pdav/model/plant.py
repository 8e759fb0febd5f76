"""The rigid body on a pivot: external torques and the attitude dynamics (eq:eom)."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from pdav import so3
from pdav.model.arrays import PlantArrays

__all__ = ["external_torque", "omega_dot", "known_torque"]

_E3 = jnp.array([0.0, 0.0, 1.0])


def external_torque(p: PlantArrays, R: Array) -> Array:  # noqa: N803 - paper's symbol
    """Torque about the pivot from propeller drag, thrust and gravity, body axes (N m).

    ``M_p + S(d e3) F_p - S(d e3) m g R^T E3`` (eq:eom_1; the thrust acts at ``d e3``).
    """
    r = p.d * _E3
    gravity_body = p.m * p.g * R[2, :]  # m g R^T E3
    return p.M_p + so3.cross(r, p.F_p) - so3.cross(r, gravity_body)


def known_torque(p: PlantArrays, R: Array, omega: Array) -> Array:  # noqa: N803
    """The paper's ``f = M_p - S(d e3) m g R^T E3 - S(omega) J omega`` (eq:u), plus thrust."""
    return external_torque(p, R) - so3.cross(omega, so3.matvec(p.J, omega))


def omega_dot(p: PlantArrays, R: Array, omega: Array, u: Array) -> Array:  # noqa: N803
    """``J omega_dot + S(omega) J omega = u + M_p - S(d e3) m g R^T E3`` (eq:eom_1), solved."""
    return so3.matvec(p.J_inv, u + known_torque(p, R, omega))
