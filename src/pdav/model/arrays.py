"""Plain-array views of the validated parameters, for the jit-compiled kernels.

These NamedTuples are JAX pytrees, so kernels can be vmapped over plants or gains (sweeps)
without the validated dataclasses of :mod:`pdav.model.params` ever meeting a tracer.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav.model.params import Gains, Plant

__all__ = ["PlantArrays", "GainArrays", "plant_arrays", "gain_arrays"]


class PlantArrays(NamedTuple):
    J: Array  # (3, 3) kg m^2
    J_inv: Array  # (3, 3)
    m: Array  # kg
    d: Array  # m
    g: Array  # m/s^2
    M_p: Array  # (3,) N m, body
    F_p: Array  # (3,) N, body


class GainArrays(NamedTuple):
    Lambda: Array
    eta: Array
    gamma: Array


def plant_arrays(p: Plant) -> PlantArrays:
    j = np.asarray(p.inertia)
    return PlantArrays(
        J=jnp.asarray(j),
        J_inv=jnp.asarray(np.linalg.inv(j)),
        m=jnp.asarray(p.mass),
        d=jnp.asarray(p.arm),
        g=jnp.asarray(p.gravity),
        M_p=jnp.asarray(p.propeller_torque),
        F_p=jnp.asarray(p.thrust),
    )


def gain_arrays(g: Gains) -> GainArrays:
    return GainArrays(jnp.asarray(g.Lambda), jnp.asarray(g.eta), jnp.asarray(g.gamma))
