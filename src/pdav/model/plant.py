"""The rigid body on a pivot: external torques and the attitude dynamics (eq:eom), for JAX arrays.

The equations are :func:`pdav.model.equations.external_torque`, ``known_torque`` and
``plant_omega_dot`` (the one model source); these wrappers take :class:`PlantArrays` and
arrays (leading batch axes broadcast).
"""

from __future__ import annotations

import pdav._jax  # noqa: F401  (float64 before any JAX use)

from jax import Array

from pdav.model.arrays import PlantArrays
from pdav.model.backends import jax_backend
from pdav.model.jax_tuples import flat_plant, from_vec, mat, vec

__all__ = ["external_torque", "omega_dot", "known_torque"]


def external_torque(p: PlantArrays, R: Array, omega: Array) -> Array:
    """Torque about the pivot from propeller drag, thrust, gravity and bearing friction,
    body axes (N m): ``M_p + S(d e3) F_p - S(d e3) m g R^T E3 - diag(c) omega`` (eq:eom_1;
    the thrust acts at ``d e3``)."""
    return from_vec(jax_backend().external_torque(flat_plant(p), mat(R), vec(omega)))


def known_torque(p: PlantArrays, R: Array, omega: Array) -> Array:
    """The paper's ``f = M_p - S(d e3) m g R^T E3 - S(omega) J omega`` (eq:u), plus thrust and
    friction (N m)."""
    return from_vec(jax_backend().known_torque(flat_plant(p), mat(R), vec(omega)))


def omega_dot(p: PlantArrays, R: Array, omega: Array, u: Array) -> Array:
    """``J omega_dot + S(omega) J omega = u + M_p - S(d e3) m g R^T E3`` (eq:eom_1), solved (rad/s^2)."""
    return from_vec(jax_backend().plant_omega_dot(flat_plant(p), mat(R), vec(omega), vec(u)))
