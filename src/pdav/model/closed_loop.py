"""The closed loop on SO(3) x R^3: plant eq:eom driven by the control law eq:u.

:func:`closed_loop_rhs` is what pdav integrates: the controller computes ``u`` from its
own plant model and the true plant responds. :func:`cld_rhs` is the paper's closed form
eq:cld, which depends on the gains and the reference only; with a perfect model the two
agree to rounding (a test checks it for random states, plants and references).
"""

from __future__ import annotations

from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

from jax import Array

from pdav.model.arrays import GainArrays, PlantArrays, gain_arrays, plant_arrays
from pdav.model.backends import jax_backend
from pdav.model.control import commanded_omega_dot, control_torque, errors
from pdav.model.jax_tuples import flat_gains, flat_plant, flat_reference, from_vec, mat, vec
from pdav.model.params import Scenario
from pdav.model.reference import ReferenceArrays, reference_arrays, reference_state

__all__ = ["LoopArrays", "loop_arrays", "closed_loop_rhs", "cld_rhs", "torque_and_errors"]


class LoopArrays(NamedTuple):
    """Everything the right-hand side needs, as a pytree."""

    plant: PlantArrays
    model: PlantArrays  # the controller's belief
    gains: GainArrays
    ref: ReferenceArrays


def loop_arrays(sc: Scenario) -> LoopArrays:
    return LoopArrays(
        plant=plant_arrays(sc.plant),
        model=plant_arrays(sc.controller_plant),
        gains=gain_arrays(sc.gains),
        ref=reference_arrays(sc.reference),
    )


def closed_loop_rhs(la: LoopArrays, t: Array, R: Array, omega: Array) -> Array:
    """Body acceleration ``omega_dot`` (rad/s^2) of the true plant under eq:u.

    :func:`pdav.model.equations.closed_loop` (the one model source). The attitude obeys
    ``R_dot = R S(omega)`` (eq:eom_2); the integrators handle that part.
    """
    table, r_start = flat_reference(la.ref)
    wdot = jax_backend().closed_loop(
        t,
        mat(R),
        vec(omega),
        flat_plant(la.plant),
        flat_plant(la.model),
        flat_gains(la.gains),
        table,
        r_start,
    )[0]
    return from_vec(wdot)


def cld_rhs(gains: GainArrays, ref_arrays: ReferenceArrays, t: Array, R: Array, omega: Array) -> Array:
    """The paper's closed-loop body acceleration eq:cld_1 (independent of J, m, d, M_p)."""
    ref = reference_state(ref_arrays, t)
    return commanded_omega_dot(errors(R, omega, ref, gains), gains)


def torque_and_errors(la: LoopArrays, t: Array, R: Array, omega: Array):
    """Control torque and the error set at one state, for diagnostics and metrics."""
    ref = reference_state(la.ref, t)
    u, err = control_torque(la.model, la.gains, R, omega, ref)
    return u, err, ref
