"""The closed loop as a python-control nonlinear input/output system (issue 15 item 5).

:func:`closed_loop_system` wraps pdav's own plant (:func:`pdav.model.plant.omega_dot`, eq:eom)
driven by its own control law (:func:`pdav.model.control.control_torque`, eq:u) and the
scenario's reference (:func:`pdav.model.reference.reference_state`) as a
``control.NonlinearIOSystem``, so that users can interconnect it with their own blocks
(actuator models, filters, disturbances) and simulate it with
``control.input_output_response``.
"""

from __future__ import annotations

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit

import jax.numpy as jnp
import numpy as np

from pdav import so3
from pdav.analysis.linear.linear_model import INPUT_NAMES, OUTPUT_NAMES
from pdav.model import plant as plant_mod
from pdav.model.closed_loop import LoopArrays, loop_arrays
from pdav.model.control import control_torque, errors
from pdav.model.params import Scenario
from pdav.model.reference import reference_state

__all__ = ["closed_loop_system", "STATE_LABELS", "state_vector", "state_from_vector"]

#: The Euclidean chart: ``R`` (body -> inertial) row by row, then the body rate.
STATE_LABELS = tuple(f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)) + ("w1", "w2", "w3")


def state_vector(R, omega) -> np.ndarray:  # noqa: N803
    """``x`` (12,) of the chart from ``R`` (3x3) and body ``omega`` (rad/s)."""
    return np.concatenate([np.asarray(R, dtype=float).reshape(9), np.asarray(omega, dtype=float)])


def state_from_vector(x) -> tuple[np.ndarray, np.ndarray]:
    """``(R, omega)`` from the chart's ``x``; ``R`` is whatever the integrator kept (no
    projection onto SO(3))."""
    x = np.asarray(x, dtype=float)
    return x[..., :9].reshape(x.shape[:-1] + (3, 3)), x[..., 9:]


@jit
def _update(la: LoopArrays, t, x, d):
    R, w = x[:9].reshape(3, 3), x[9:]
    ref = reference_state(la.ref, t)
    u, _ = control_torque(la.model, la.gains, R, w, ref)  # eq:u
    w_dot = plant_mod.omega_dot(la.plant, R, w, u + d)  # eq:eom_1, disturbance at the input
    return jnp.concatenate([(R @ so3.hat(w)).reshape(9), w_dot])  # eq:eom_2: R_dot = R S(omega)


@jit
def _output(la: LoopArrays, t, x):
    R, w = x[:9].reshape(3, 3), x[9:]
    err = errors(R, w, reference_state(la.ref, t), la.gains)
    return jnp.stack([err.e_q[0], err.e_q[1], err.e_omega[2]])  # eq:eq, eq:eo


def closed_loop_system(scenario: Scenario, name: str = "pdav_closed_loop"):
    """The scenario's closed loop as a ``control.NonlinearIOSystem``.

    State (12, a Euclidean chart of SO(3) x R^3 embedded in R^9 x R^3): the attitude
    matrix ``R`` (body -> inertial) flattened row by row (``R11, R12, ..., R33``,
    dimensionless), then the body angular velocity ``w1, w2, w3`` (rad/s). The dynamics are
    ``R_dot = R S(omega)`` (eq:eom_2) and ``J omega_dot + S(omega) J omega = u + d + f``
    (eq:eom_1) with ``u`` from eq:u computed from the controller's model and the
    scenario's reference at time ``t`` (s, from the start of the reference). A general-purpose
    integrator keeps ``R`` orthogonal only to its tolerance (``R_dot = R S(omega)`` keeps
    ``R^T R`` constant in exact arithmetic); pdav's own integrators stay on SO(3) to rounding.

    Inputs ``d1, d2, d3``: torque disturbance at the plant input (N m, body). Outputs as in
    :func:`pdav.analysis.linear.linear_model.linear_model`: ``e_q1, e_q2`` (body components of
    eq:eq, dimensionless) and ``e_omega3`` (eq:eo, rad/s). Initial state for a scenario:
    ``state_vector(*pdav.integrate.simulate.initial_state(scenario))``.
    """
    import control

    la = loop_arrays(scenario)

    def updfcn(t, x, u, params):
        return np.asarray(_update(la, float(t), jnp.asarray(x, dtype=float), jnp.asarray(u, dtype=float)))

    def outfcn(t, x, u, params):
        return np.asarray(_output(la, float(t), jnp.asarray(x, dtype=float)))

    return control.nlsys(
        updfcn, outfcn, states=list(STATE_LABELS), inputs=list(INPUT_NAMES),
        outputs=list(OUTPUT_NAMES), name=name,
    )  # fmt: skip
