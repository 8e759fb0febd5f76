"""State-space models of the closed loop at an equilibrium, for python-control (issue 15).

:func:`linear_model` returns ``x_dot = A x + B d``, ``y = C x + D d`` at one equilibrium of
eq:cle in one of two charts (docs/linear_models.md):

``frame="frozen"``
    The paper's eq:mat at ``t = 0``: ``x = (xi, dw)``, ``R = exp(S(xi)) R_e``, ``xi``
    (rad) an *inertial* rotation vector, ``omega = omega_e + dw`` (rad/s, body). ``A`` is
    :func:`pdav.analysis.linear.linearize.paper_A` (rounding residues removed as in
    :func:`~pdav.analysis.linear.linearize.frozen_eigen`), so its poles are the paper's frozen
    eigenvalues. Along the spinning equilibrium this ``A`` is periodic; its eigenvalues are
    not the characteristic exponents.
``frame="body"``
    The time-invariant linearization in the co-rotating body chart of
    :func:`pdav.analysis.linear.floquet.perturb`: ``R = R_e(t) exp(S(eta))`` (``eta`` rad, body),
    ``omega = omega_e + dw``. Its poles are the true exponents (``-Lambda/eta`` x2,
    ``-gamma`` x3 and the symmetry's 0 at the desired equilibrium).

In both, the input ``d`` (N m, body) is a torque disturbance added to the control torque at
the plant input, ``J omega_dot + S(omega) J omega = u + d + ...`` (eq:eom_1); the outputs
are the controller's own errors, linearized: ``y = (e_q1, e_q2, e_omega3)`` with ``e_q =
R^T S(q_d) q`` (eq:eq, body, dimensionless: ``|e_q|`` is the sine of the pointing error
angle, so rad to first order; ``e_q3 = 0`` identically because ``e_q`` is normal to ``R^T q
= e3``, hence only two components) and ``e_omega3`` the third body component of ``e_omega =
omega - R^T R_d omega_d`` (eq:eo, rad/s), the spin error. ``D = 0``.

Every matrix comes from ``jax.jacfwd`` of pdav's own code: ``A`` (frozen) from eq:mat as
implemented in :func:`~pdav.analysis.linear.linearize.paper_A` (which equals the autodiff Jacobian
of eq:cld, tests/test_linearize.py); ``A`` (body) from the plant :func:`pdav.model.plant.
omega_dot` driven by :func:`pdav.model.control.control_torque` (:func:`broken_loop`); ``B``
from ``omega_dot`` in ``u``; ``C`` from :func:`pdav.model.control.errors`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit_traced_cache

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav import so3
from pdav.errors import ParameterError
from pdav.model import plant as plant_mod
from pdav.model.arrays import PlantArrays, plant_arrays
from pdav.model.control import control_torque, errors
from pdav.model.equilibria import EQUILIBRIA, Equilibrium
from pdav.model.equilibria import equilibrium as equilibrium_point
from pdav.model.params import Scenario

__all__ = [
    "LINEAR_FRAMES",
    "LinearModel",
    "linear_model",
    "BrokenLoop",
    "broken_loop",
    "STATE_NAMES",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
]

#: The two charts of :func:`linear_model`.
LINEAR_FRAMES = ("frozen", "body")

STATE_NAMES: dict[str, tuple[str, ...]] = {
    "frozen": ("xi1", "xi2", "xi3", "dw1", "dw2", "dw3"),
    "body": ("eta1", "eta2", "eta3", "dw1", "dw2", "dw3"),
}
STATE_UNITS = ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
INPUT_NAMES = ("d1", "d2", "d3")
INPUT_UNITS = ("N m", "N m", "N m")
OUTPUT_NAMES = ("e_q1", "e_q2", "e_omega3")
OUTPUT_UNITS = ("1", "1", "rad/s")

#: An equilibrium of the actual loop (plant + controller's model) must have
#: ``|omega_dot| <= EQUILIBRIUM_TOL * max(1, omega_d^2)`` (rad/s^2): rounding of ``S(omega) J
#: omega`` at the spin, far below any physical residue.
EQUILIBRIUM_TOL = 1e-9


def _chart(eq: Equilibrium, body: Array, x: Array) -> tuple[Array, Array, Array]:
    """``(R, omega, rot_dot)`` of chart coordinates ``x`` at ``t = 0``.

    ``body`` (a traced boolean, so that one compilation serves both charts) selects the
    frame. ``frame="body"`` is the chart of :func:`pdav.analysis.linear.floquet.perturb`; ``rot_dot`` is
    ``eta_dot`` of ``R_dot = R S(omega)`` in it (as in floquet's ``_true_A``): ``exp(S(eta))^-1
    d/dt exp(S(eta)) = S(omega - exp(S(eta))^T omega_e)``, solved by ``dexp^-1``.
    ``frame="frozen"`` is eq:delR/eq:delo; its ``rot_dot`` is not used (the paper's ``xi``
    row, eq:Ddelqint_3, is part of :func:`paper_A`).
    """
    rot, dw = x[:3], x[3:]
    E = so3.expm_so3(rot)
    w = eq.omega + dw  # eq:delo
    R = jnp.where(body, so3.matmul(eq.R, E), so3.matmul(E, eq.R))  # body chart, or eq:delR
    rot_dot = jnp.where(body, so3.dexpinv(rot, w - so3.matTvec(E, eq.omega)), 0.0)
    return R, w, rot_dot


def _outputs(eq: Equilibrium, R: Array, w: Array) -> Array:  # noqa: N803
    err = errors(R, w, eq.ref_state, eq.gains)
    return jnp.stack([err.e_q[0], err.e_q[1], err.e_omega[2]])  # eq:eq, eq:eo


@jit_traced_cache  # jit, its traced program kept on disk (tracing it: ~0.6 s a process)
def _jacobians(eq: Equilibrium, plant: PlantArrays, model: PlantArrays, frame: Array):
    """``A_p, B_p`` (plant, torque input), ``K = du/dx`` (controller), ``C`` at ``x = 0``."""
    x0 = jnp.zeros(6)

    def torque(x):
        R, w, _ = _chart(eq, frame, x)
        return control_torque(model, eq.gains, R, w, eq.ref_state)[0]  # eq:u

    u0 = torque(x0)

    def plant_field(x, u):
        R, w, rot_dot = _chart(eq, frame, x)
        return jnp.concatenate([rot_dot, plant_mod.omega_dot(plant, R, w, u)])  # eq:eom

    def out(x):
        R, w, _ = _chart(eq, frame, x)
        return _outputs(eq, R, w)

    a_p = jax.jacfwd(plant_field, 0)(x0, u0)
    b_p = jax.jacfwd(plant_field, 1)(x0, u0)
    k = jax.jacfwd(torque)(x0)
    c = jax.jacfwd(out)(x0)
    return a_p, b_p, k, c, u0, plant_field(x0, u0)[3:]


@dataclass(frozen=True)
class BrokenLoop:
    """The loop at an equilibrium broken at the plant input (body chart unless ``frame``).

    Plant ``x_dot = A_p x + B_p u`` (``u`` the torque perturbation, N m, body) and the
    controller's static state feedback ``u = K x`` (eq:u linearized; the control law has no
    state of its own), so the closed loop is ``A_p + B_p K``. ``u_eq`` is the torque at the
    equilibrium (N m), ``residual`` the plant's ``|omega_dot|`` there (rad/s^2).
    """

    frame: str
    A_p: np.ndarray
    B_p: np.ndarray
    K: np.ndarray
    C: np.ndarray
    u_eq: np.ndarray
    residual: float

    @property
    def A(self) -> np.ndarray:  # noqa: N802
        """The closed-loop matrix ``A_p + B_p K`` (1/s and 1/s^2 blocks)."""
        return self.A_p + self.B_p @ self.K

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: matrices as nested lists."""
        keys = ("A_p", "B_p", "K", "C", "u_eq")
        return {
            "frame": self.frame,
            "residual": self.residual,
            **{k: getattr(self, k).tolist() for k in keys},
        }


def broken_loop(eq: Equilibrium, scenario: Scenario, frame: str = "body") -> BrokenLoop:
    """Linearize plant (eq:eom, torque input) and controller (eq:u) separately at ``eq``.

    Uses the scenario's true plant and the controller's model of it, so a model mismatch
    shows up in ``A_p + B_p K``. Raises :class:`ParameterError` when ``eq`` is not an
    equilibrium of that loop (the mismatch then moves it).
    """
    if frame not in LINEAR_FRAMES:
        raise ParameterError("frame", frame, "must be 'frozen' or 'body'")
    a_p, b_p, k, c, u0, wdot = _jacobians(
        eq,
        plant_arrays(scenario.plant),
        plant_arrays(scenario.controller_plant),
        jnp.asarray(frame == "body"),
    )
    res = float(jnp.max(jnp.abs(wdot)))
    if not res <= EQUILIBRIUM_TOL * max(1.0, eq.spin**2):
        raise ParameterError(
            "scenario",
            "controller_model",
            f"the {eq.which} point of eq:cle is no equilibrium of this plant and controller "
            f"model (|omega_dot| = {res:.3g} rad/s^2 there); linearize with a matching model",
        )
    return BrokenLoop(frame, np.asarray(a_p), np.asarray(b_p), np.asarray(k), np.asarray(c),
                      np.asarray(u0), res)  # fmt: skip


def _clean(m: np.ndarray, scale: float) -> np.ndarray:
    """Entries below ``1e-12 scale`` set to zero: the rounding residues of ``exp(pi S(e1))``
    (``sin(pi) * 1e6``), for the reason given in :func:`pdav.analysis.linear.linearize.clean`."""
    return np.where(np.abs(m) < 1e-12 * scale, 0.0, m)


@dataclass(frozen=True)
class LinearModel:
    """``x_dot = A x + B d``, ``y = C x + D d`` at one equilibrium (NumPy float64).

    ``A`` (6x6; blocks 1/s, 1, 1/s^2, 1/s), ``B`` (6x3, rad/s^2 per N m), ``C`` (3x6), ``D``
    (3x3, zero). Names and units of states, inputs, outputs in the tuples; ``frame`` and the
    chart as in the module docstring; ``omega_d`` the spin (rad/s); ``gains`` Lambda, eta,
    gamma.
    """

    equilibrium: str
    frame: str
    omega_d: float
    gains: tuple[float, float, float]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    state_units: tuple[str, ...]
    inputs: tuple[str, ...] = INPUT_NAMES
    input_units: tuple[str, ...] = INPUT_UNITS
    outputs: tuple[str, ...] = OUTPUT_NAMES
    output_units: tuple[str, ...] = OUTPUT_UNITS

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (1/s), by decreasing real part."""
        lam = np.linalg.eigvals(self.A)
        return lam[np.argsort(-lam.real, kind="stable")]

    def to_control(self):
        """The model as a ``control.StateSpace`` with the state, input and output labels."""
        import control

        return control.ss(
            self.A, self.B, self.C, self.D,
            states=list(self.states), inputs=list(self.inputs), outputs=list(self.outputs),
            name=f"pdav_{self.equilibrium}_{self.frame}",
        )  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: matrices as nested lists, names, units, poles as ``[re, im]`` pairs."""
        return {
            "equilibrium": self.equilibrium,
            "frame": self.frame,
            "omega_d": self.omega_d,
            "gains": dict(zip(("Lambda", "eta", "gamma"), self.gains, strict=True)),
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "states": list(self.states),
            "state_units": list(self.state_units),
            "inputs": list(self.inputs),
            "input_units": list(self.input_units),
            "outputs": list(self.outputs),
            "output_units": list(self.output_units),
            "poles": [[float(z.real), float(z.imag)] for z in self.poles()],
        }


def linear_model(
    scenario: Scenario,
    equilibrium: str = "desired",
    frame: str = "frozen",
    *,
    spin: float | None = None,
) -> LinearModel:
    """The state-space model of the closed loop at an equilibrium of eq:cle.

    Args:
        scenario: gains, plant and controller model (the reference is the constant one of
            Sec. eig with the scenario's spin, :func:`pdav.model.equilibria.equilibrium`).
        equilibrium: ``"desired"`` or ``"antipodal"``.
        frame: ``"frozen"`` (the paper's eq:mat at ``t = 0``, ``x = (xi [rad, inertial],
            dw [rad/s, body])``) or ``"body"`` (time-invariant, ``x = (eta [rad, body],
            dw)``, poles = true exponents). See the module docstring for ``d`` and ``y``.
        spin: ``omega_d`` (rad/s) instead of the scenario's.

    ``frame="frozen"`` transcribes eq:cld, which assumes that the controller's model is the
    plant; with a different ``controller_model`` it raises :class:`ParameterError` (the
    body frame linearizes the actual plant and model).
    """
    which = equilibrium
    if which not in EQUILIBRIA:
        raise ParameterError("equilibrium", which, "must be 'desired' or 'antipodal'")
    if frame not in LINEAR_FRAMES:
        raise ParameterError("frame", frame, "must be 'frozen' or 'body'")
    if spin is not None and not (math.isfinite(float(spin)) and float(spin) != 0.0):
        raise ParameterError("spin", spin, "must be a finite, nonzero spin in rad/s")
    eq = equilibrium_point(scenario, which, spin=spin)
    loop = broken_loop(eq, scenario, frame)
    if frame == "frozen":
        if scenario.controller_model is not None and scenario.controller_model != scenario.plant:
            raise ParameterError(
                "frame", frame, "eq:mat assumes the controller's model is the plant; use frame='body'"
            )
        from pdav.analysis.linear.linearize import clean, paper_A

        A = clean(np.asarray(paper_A(eq.R, eq.omega, eq.ref_state, eq.gains)))  # eq:mat
        # the xi row of eq:mat (eq:Ddelqint_3) is kinematics and holds no torque
        B = np.vstack([np.zeros((3, 3)), loop.B_p[3:]])
    else:
        A = loop.A
        A = _clean(A, float(np.max(np.abs(A))))
        B = loop.B_p
    B = _clean(B, float(np.max(np.abs(B))))
    C = _clean(loop.C, float(np.max(np.abs(loop.C))))
    g = eq.gains
    return LinearModel(
        equilibrium=which,
        frame=frame,
        omega_d=eq.spin,
        gains=(float(g.Lambda), float(g.eta), float(g.gamma)),
        A=np.asarray(A, dtype=np.float64),
        B=np.asarray(B, dtype=np.float64),
        C=np.asarray(C, dtype=np.float64),
        D=np.zeros((3, 3)),
        states=STATE_NAMES[frame],
        state_units=STATE_UNITS,
    )
