"""Plain-array views of the validated parameters, for the jit-compiled kernels.

These NamedTuples are JAX pytrees, so kernels can be vmapped over plants or gains (sweeps)
without the validated dataclasses of :mod:`pdav.model.params` ever meeting a tracer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from pdav.model import layout
from pdav.model.params import Gains, Plant, Scenario

if TYPE_CHECKING:  # JAX is imported where it is used: the NumPy path (xp=np) loads none
    import pdav._jax  # noqa: F401

    from jax import Array

__all__ = [
    "PlantArrays",
    "GainArrays",
    "plant_arrays",
    "gain_arrays",
    "pack_plant",
    "pack_gains",
    "pack_reference",
    "pack_loop",
    "pack_scenario",
]


def _jnp() -> Any:
    import pdav._jax  # noqa: F401  (float64 before any JAX use)

    import jax.numpy as jnp

    return jnp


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


def plant_arrays(p: Plant, xp: Any = None) -> PlantArrays:
    """The plant as JAX arrays (NumPy arrays for ``xp=numpy``: no JAX is imported)."""
    xp = _jnp() if xp is None else xp
    j = np.asarray(p.inertia)
    return PlantArrays(
        J=xp.asarray(j),
        J_inv=xp.asarray(np.linalg.inv(j)),
        m=xp.asarray(p.mass),
        d=xp.asarray(p.arm),
        g=xp.asarray(p.gravity),
        M_p=xp.asarray(p.propeller_torque),
        F_p=xp.asarray(p.thrust),
    )


def gain_arrays(g: Gains, xp: Any = None) -> GainArrays:
    """The gains as JAX arrays (NumPy arrays for ``xp=numpy``)."""
    xp = _jnp() if xp is None else xp
    return GainArrays(xp.asarray(g.Lambda), xp.asarray(g.eta), xp.asarray(g.gamma))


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


def pack_scenario(sc: Scenario) -> tuple[np.ndarray, ...]:
    """``pack_loop(loop_arrays(sc))`` built in NumPy alone, for the compiled kernels of a
    command that needs no JAX (``pdav simulate``: importing JAX costs 1-1.5 s). The fields
    are those of :func:`pdav.model.closed_loop.loop_arrays` (a test checks the two agree)."""
    from pdav.model.reference import reference_arrays

    table, r_start = pack_reference(reference_arrays(sc.reference, xp=np))
    plant, model = pack_plant(plant_arrays(sc.plant, np)), pack_plant(plant_arrays(sc.controller_plant, np))
    return plant, model, pack_gains(gain_arrays(sc.gains, np)), table, r_start
