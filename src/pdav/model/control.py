"""The PDAV control law for JAX arrays: error function, error vectors, sliding variable,
torque (eq:u).

The equations are :func:`pdav.model.equations.errors`, ``commanded_omega_dot`` and
``control_torque`` (the one model source); these wrappers take arrays and the pytrees of
:mod:`pdav.model.arrays`.
"""

from __future__ import annotations

from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

from jax import Array

from pdav.model.arrays import GainArrays, PlantArrays
from pdav.model.backends import jax_backend
from pdav.model.jax_tuples import flat_gains, flat_plant, from_vec, mat, vec
from pdav.model.reference import ReferenceState

__all__ = ["Errors", "errors", "commanded_omega_dot", "control_torque"]


class Errors(NamedTuple):
    """The controller's errors at one state (body frame unless noted)."""

    Psi: Array  # eq:psi, dimensionless in [0, 2]
    Psi_dot: Array  # eq:dpsi, 1/s
    e_q: Array  # eq:eq
    e_q_dot: Array  # eq:deq, 1/s
    e_omega: Array  # eq:eo, rad/s
    s: Array  # eq:S
    alpha: Array  # eq:u, rad/s^2


def _ref_tuples(ref: ReferenceState) -> tuple[tuple, tuple, tuple, tuple, tuple]:
    return mat(ref.R_d), vec(ref.q_d), vec(ref.q_d_dot), vec(ref.omega_d), vec(ref.omega_d_dot)


def _as_errors(err: tuple) -> Errors:
    psi, psi_dot, e_q, e_q_dot, e_w, s, alpha = err
    return Errors(psi, psi_dot, from_vec(e_q), from_vec(e_q_dot), from_vec(e_w), from_vec(s), from_vec(alpha))


def errors(R: Array, omega: Array, ref: ReferenceState, gains: GainArrays) -> Errors:
    """Evaluate eq:psi, eq:eq, eq:eo, eq:dpsi, eq:deq and ``s`` (eq:S) at ``(R, omega)``."""
    return _as_errors(jax_backend().errors(mat(R), vec(omega), *_ref_tuples(ref), flat_gains(gains)))


def commanded_omega_dot(err: Errors, gains: GainArrays) -> Array:
    """The closed-loop body acceleration eq:cld_1 that the control law imposes (rad/s^2)."""
    return from_vec(
        jax_backend().commanded_omega_dot(
            err.Psi,
            err.Psi_dot,
            vec(err.e_q),
            vec(err.e_q_dot),
            vec(err.s),
            vec(err.alpha),
            flat_gains(gains),
        )
    )


def control_torque(
    model: PlantArrays,
    gains: GainArrays,
    R: Array,
    omega: Array,
    ref: ReferenceState,
) -> tuple[Array, Errors]:
    """Control torque ``u`` (N m, body) of eq:u_1, computed from the controller's plant model.

    ``u = eta^-1 J (-eta alpha - (Lambda + Psi) e_q_dot - Psi_dot e_q - gamma s) - f``, which
    is ``J * (eq:cld_1) - f``: with a perfect model the plant then follows eq:cld exactly.
    """
    u, err = jax_backend().control_torque(
        flat_plant(model), flat_gains(gains), mat(R), vec(omega), *_ref_tuples(ref)
    )
    return from_vec(u), _as_errors(err)
