"""The PDAV control law: error function, error vectors, sliding variable, torque (eq:u)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from pdav import so3
from pdav.model.arrays import GainArrays, PlantArrays
from pdav.model.plant import known_torque
from pdav.model.reference import ReferenceState

__all__ = ["Errors", "errors", "commanded_omega_dot", "control_torque"]

_E3 = jnp.array([0.0, 0.0, 1.0])


class Errors(NamedTuple):
    """The controller's errors at one state (body frame unless noted)."""

    Psi: Array  # eq:psi, dimensionless in [0, 2]
    Psi_dot: Array  # eq:dpsi, 1/s
    e_q: Array  # eq:eq
    e_q_dot: Array  # eq:deq, 1/s
    e_omega: Array  # eq:eo, rad/s
    s: Array  # eq:S
    alpha: Array  # eq:u, rad/s^2


def errors(R: Array, omega: Array, ref: ReferenceState, gains: GainArrays) -> Errors:  # noqa: N803
    """Evaluate eq:psi, eq:eq, eq:eo, eq:dpsi, eq:deq and ``s`` (eq:S) at ``(R, omega)``."""
    q = R[:, 2]
    psi = 1.0 - so3.dot(q, ref.q_d)  # eq:psi
    e_q = so3.matTvec(R, so3.cross(ref.q_d, q))  # eq:eq
    w_d_body = so3.matTvec(R, so3.matvec(ref.R_d, ref.omega_d))  # R^T R_d omega_d
    e_omega = omega - w_d_body  # eq:eo
    q_dot = so3.matvec(R, so3.cross(omega, _E3))  # eq:dq
    e_q_dot = so3.matTvec(R, so3.cross(ref.q_d_dot, q) + so3.cross(ref.q_d, q_dot)) - so3.cross(
        omega, e_q
    )  # eq:deq
    # eq:dpsi is R e_q . R e_omega; R is orthogonal, so this is e_q . e_omega
    psi_dot = so3.dot(e_q, e_omega)
    alpha = so3.cross(omega, w_d_body) - so3.matTvec(R, so3.matvec(ref.R_d, ref.omega_d_dot))
    s = (gains.Lambda + psi) * e_q + gains.eta * e_omega  # eq:S
    return Errors(psi, psi_dot, e_q, e_q_dot, e_omega, s, alpha)


def commanded_omega_dot(err: Errors, gains: GainArrays) -> Array:
    """The closed-loop body acceleration eq:cld_1 that the control law imposes (rad/s^2)."""
    lam = gains.Lambda + err.Psi
    return (-lam * err.e_q_dot - err.Psi_dot * err.e_q - gains.gamma * err.s) / gains.eta - err.alpha


def control_torque(
    model: PlantArrays,
    gains: GainArrays,
    R: Array,  # noqa: N803
    omega: Array,
    ref: ReferenceState,
) -> tuple[Array, Errors]:
    """Control torque ``u`` (N m, body) of eq:u_1, computed from the controller's plant model.

    ``u = eta^-1 J (-eta alpha - (Lambda + Psi) e_q_dot - Psi_dot e_q - gamma s) - f``, which
    is ``J * (eq:cld_1) - f``: with a perfect model the plant then follows eq:cld exactly.
    """
    err = errors(R, omega, ref, gains)
    u = so3.matvec(model.J, commanded_omega_dot(err, gains)) - known_torque(model, R, omega)
    return u, err
