"""Plain-array views of the validated parameters, for the jit-compiled kernels.

These NamedTuples are JAX pytrees, so kernels can be vmapped over plants or gains (sweeps)
without the validated dataclasses of :mod:`pdav.model.params` ever meeting a tracer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from pdav.model import layout
from pdav.model.params import Gains, Plant, Scenario, plant_parameters

if TYPE_CHECKING:  # JAX is imported where it is used: the NumPy path (xp=np) loads none
    import pdav._jax  # noqa: F401

    from jax import Array

__all__ = [
    "PlantArrays",
    "GainArrays",
    "plant_arrays",
    "flat_plant_values",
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
    """The plant as the flat array of :mod:`pdav.model.layout` (``(..., PLANT_SIZE)``,
    leading axes batch): the slots are derived from :class:`~pdav.model.params.Plant`'s
    declaration, so nothing here names a parameter."""

    flat: Array

    @property
    def J(self) -> Array:
        """The inertia ``J`` (..., 3, 3) (kg m^2), read from its slot."""
        at = layout.P_J
        return self.flat[..., at : at + 9].reshape(self.flat.shape[:-1] + (3, 3))


class GainArrays(NamedTuple):
    Lambda: Array
    eta: Array
    gamma: Array


def plant_arrays(p: Plant, xp: Any = None) -> PlantArrays:
    """The plant as JAX arrays (NumPy arrays for ``xp=numpy``: no JAX is imported)."""
    xp = _jnp() if xp is None else xp
    return PlantArrays(xp.asarray(flat_plant_values(p)))


def flat_plant_values(p: Plant) -> np.ndarray:
    """Every declared parameter of ``p`` and its derived slots at their layout offsets."""
    out = np.zeros(layout.PLANT_SIZE)
    for name, spec in plant_parameters().items():
        value = spec.value(name, p)
        for slot, v in ((name, value), *((d, fn(value)) for d, fn in spec.derived)):
            at, size = layout.PLANT_SLOTS[slot]
            out[at : at + size] = np.asarray(v, dtype=float).reshape(size)
    return out


def gain_arrays(g: Gains, xp: Any = None) -> GainArrays:
    """The gains as JAX arrays (NumPy arrays for ``xp=numpy``)."""
    xp = _jnp() if xp is None else xp
    return GainArrays(xp.asarray(g.Lambda), xp.asarray(g.eta), xp.asarray(g.gamma))


def pack_plant(p: PlantArrays) -> np.ndarray:
    """The plant as the flat float64 array of :mod:`pdav.model.layout` (``PLANT_SIZE``)."""
    return np.array(p.flat, dtype=float)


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
