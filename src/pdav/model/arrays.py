"""Plain-array views of the validated parameters, for the jit-compiled kernels.

These NamedTuples are JAX pytrees, so kernels can be vmapped over plants or gains (sweeps)
without the validated dataclasses of :mod:`pdav.model.params` ever meeting a tracer.
"""

from __future__ import annotations

from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav.model import layout
from pdav.model.params import Gains, Plant

__all__ = [
    "PlantArrays",
    "GainArrays",
    "plant_arrays",
    "gain_arrays",
    "pack_plant",
    "pack_gains",
    "pack_reference",
    "pack_loop",
]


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


def pack_plant(p: PlantArrays) -> np.ndarray:
    """The plant as the flat array of :mod:`pdav.model.layout` (``PLANT_SIZE`` float64)."""
    out = np.zeros(layout.PLANT_SIZE)
    out[layout.P_J : layout.P_J + 9] = np.asarray(p.J, dtype=float).reshape(9)
    out[layout.P_J_INV : layout.P_J_INV + 9] = np.asarray(p.J_inv, dtype=float).reshape(9)
    out[layout.P_MASS], out[layout.P_ARM], out[layout.P_GRAVITY] = float(p.m), float(p.d), float(p.g)
    out[layout.P_M_P : layout.P_M_P + 3] = np.asarray(p.M_p, dtype=float)
    out[layout.P_F_P : layout.P_F_P + 3] = np.asarray(p.F_p, dtype=float)
    return out


def pack_gains(g: GainArrays) -> np.ndarray:
    out = np.zeros(layout.GAINS_SIZE)
    out[layout.G_LAMBDA] = float(g.Lambda)
    out[layout.G_ETA] = float(g.eta)
    out[layout.G_GAMMA] = float(g.gamma)
    return out


def pack_reference(ra) -> tuple[np.ndarray, np.ndarray]:
    """``(table, r_start)`` of a :class:`~pdav.model.reference.ReferenceArrays`: the segment
    table of :mod:`pdav.model.layout` and the (K, 9) start rotations."""
    nk = np.asarray(ra.t0).shape[0]
    table = np.zeros(layout.ref_size(nk))
    table[layout.REF_SPIN], table[layout.REF_CONSISTENT] = float(ra.spin), float(ra.consistent)
    for k in range(nk):
        b = layout.REF_SEG0 + layout.SEG_STRIDE * k
        table[b + layout.SEG_AXIS : b + layout.SEG_AXIS + 3] = np.asarray(ra.axes[k])
        table[b + layout.SEG_T0] = float(ra.t0[k])
        table[b + layout.SEG_DURATION] = float(ra.durations[k])
        table[b + layout.SEG_ANGLE] = float(ra.angles[k])
        table[b + layout.SEG_C] = float(ra.c[k])
        table[b + layout.SEG_PSI_BEFORE] = float(ra.psi_before[k])
    return table, np.asarray(ra.r_start, dtype=float).reshape(nk, 9).copy()


def pack_loop(la) -> tuple[np.ndarray, ...]:
    """``(plant, model, gains, ref, r_start)`` of a :class:`~pdav.model.closed_loop.LoopArrays`."""
    table, r_start = pack_reference(la.ref)
    return pack_plant(la.plant), pack_plant(la.model), pack_gains(la.gains), table, r_start
