"""The second computation of the sampled loop's Jacobian: the zero-order hold of the
body-frame linear plant closed by the controller's gain (and the frozen plant's, which
shows what a hold written in the wrong frame loses). Semantics:
:mod:`pdav.analysis.sampled.sampling`."""

from __future__ import annotations

import math

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
from jax import Array

from pdav import so3
from pdav.analysis.sampled.sampled_map import LoopPoint, controller_gain
from pdav.errors import ParameterError
from pdav.model.arrays import PlantArrays, pack_plant, plant_arrays
from pdav.model.params import Plant
from pdav.model.plant import omega_dot

__all__ = [
    "body_plant_model",
    "zoh_jacobian",
    "frozen_zoh_jacobian",
    "reduced",
    "loop_holds",
    "loop_matrix",
    "symmetry_residual",
    "spectral_radius",
]

_E3 = np.array([0.0, 0.0, 1.0])

# --------------------------------------------------------------------------------------
# The independent computation: ZOH of the body-frame linear plant
# --------------------------------------------------------------------------------------


@jit
def _plant_jacobian(plant: Array, spin: Array) -> Array:
    """``d omega_dot / d(eta, dw, tau)`` (3x9) of eq:eom_1 at ``R = exp(S(eta))``,
    ``omega = spin e3 + dw`` and torque ``tau``, at zero (autodiff of the one model source)."""

    def f(x):
        return omega_dot(PlantArrays(plant), so3.expm_so3(x[:3]), spin * jnp.asarray(_E3) + x[3:6], x[6:])

    return jax.jacfwd(f)(jnp.zeros(9))


def body_plant_model(plant: Plant, spin: float, bandwidth_hz: float | None = None):
    """``(A, B)`` of the open-loop plant linearized at the desired equilibrium, body chart.

    The chart's kinematics ``eta_dot = dw - S(omega_e) eta`` (``R = R_e exp(S(eta))`` with
    ``R_e_dot = R_e S(omega_e)``), and eq:eom_1 differentiated (autodiff of
    :func:`pdav.model.plant.omega_dot`: every torque of the model is in it, gravity about the
    pivot, the gyroscopic term and the bearing friction). It is independent of the controller
    and of the sampled map: the ZOH of it closed by ``K`` is the second computation of ``M``.
    ``R_e^T E3 = e3`` at every instant of the equilibrium, so the model does not depend on
    time. A test pins it to the hand-written form ``J dw_dot = tau + m g d (I - e3 e3^T) eta +
    (S(J omega_e) - S(omega_e) J - diag(c)) dw``. With a lag of ``bandwidth_hz`` the torque is
    a state, ``tau_dot = w_b (c - tau)``, and the input is the command ``c``. Units: rad,
    rad/s, N m; ``A`` 1/s.
    """
    w_e = spin * _E3
    jac = np.asarray(_plant_jacobian(jnp.asarray(pack_plant(plant_arrays(plant))), jnp.asarray(float(spin))))
    A = np.zeros((6, 6))
    A[:3, :3] = -np.asarray(so3.hat(w_e))
    A[:3, 3:] = np.eye(3)
    A[3:, :] = jac[:, :6]
    B = np.vstack([np.zeros((3, 3)), jac[:, 6:]])
    if bandwidth_hz is None:
        return A, B
    wb = 2.0 * math.pi * bandwidth_hz
    Aa = np.zeros((9, 9))
    Aa[:6, :6] = A
    Aa[:6, 6:] = B
    Aa[6:, 6:] = -wb * np.eye(3)
    Ba = np.vstack([np.zeros((6, 3)), wb * np.eye(3)])
    return Aa, Ba


def _zoh(A: np.ndarray, B: np.ndarray, dt: float, method: str) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Gamma)`` of the zero-order hold over ``dt`` s."""
    if method == "control":
        import control

        sys = control.sample_system(control.ss(A, B, np.eye(A.shape[0]), 0.0), dt, method="zoh")
        return np.asarray(sys.A), np.asarray(sys.B)
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:] = B
    E = scipy.linalg.expm(big * dt)
    return E[:n, :n], E[:n, n:]


def loop_holds(A: np.ndarray, B: np.ndarray, pt: LoopPoint, method: str) -> tuple[np.ndarray, ...]:
    """The zero-order holds of one period, ``(P, G)`` or, with a delay fraction ``f``, ``(P1,
    G1, P2, G2)`` over ``f`` and ``T - f``: what :func:`loop_matrix` needs of the plant,
    independent of the controller's gain (computed once for many gains)."""
    _, f = pt.implementation.delay_periods
    if pt.layout(1 if pt.delay == 0.0 else 2).split:
        return (*_zoh(A, B, f, method), *_zoh(A, B, pt.period - f, method))
    return _zoh(A, B, pt.period, method)


def loop_matrix(holds: tuple[np.ndarray, ...], K: np.ndarray, pt: LoopPoint) -> np.ndarray:
    """The discrete loop ``X_{k+1} = M X_k``, ``X = (x, buffer)``, in :func:`_chart_map`'s
    order, from :func:`loop_holds` and the gain ``K`` (``M`` is affine in ``K``)."""
    lay = pt.layout(1 if pt.delay == 0.0 else 2)
    nx, nb = holds[0].shape[0], lay.n_buffer
    N = 6 + 3 * nb + (nx - 6)
    # commands as rows of X: buffer j, then u_k = K (eta, dw)
    cmd = []
    for j in range(nb):
        s = np.zeros((3, N))
        s[:, 6 + 3 * j : 9 + 3 * j] = np.eye(3)
        cmd.append(s)
    ku = np.zeros((3, N))
    ku[:, :6] = K
    cmd.append(ku)
    sel_x = np.zeros((nx, N))
    sel_x[:6, :6] = np.eye(6)
    if nx > 6:
        sel_x[6:, 6 + 3 * nb :] = np.eye(nx - 6)
    if lay.split:
        P1, G1, P2, G2 = holds
        x_next = P2 @ (P1 @ sel_x + G1 @ cmd[0]) + G2 @ cmd[1]
    else:
        P, G = holds
        x_next = P @ sel_x + G @ cmd[0]
    rows = [x_next[:6]] + cmd[1:] + ([x_next[6:]] if nx > 6 else [])
    return np.vstack(rows)


def _loop_matrix(A, B, K, pt: LoopPoint, method: str) -> np.ndarray:
    """:func:`loop_matrix` of the holds of ``(A, B)``."""
    return loop_matrix(loop_holds(A, B, pt, method), K, pt)


def zoh_jacobian(pt: LoopPoint, method: str = "control") -> np.ndarray:
    """``M`` from the ZOH of :func:`body_plant_model` closed by :func:`controller_gain`.

    ``method="control"``: python-control ``sample_system(..., "zoh")`` (a delay fraction
    ``f`` is two holds, over ``f`` and ``T - f``); ``"expm"``: scipy's ``expm`` of
    ``[[A, B], [0, 0]]``.
    """
    if method not in ("control", "expm"):
        raise ParameterError("method", method, "must be 'control' or 'expm'")
    A, B = body_plant_model(pt.scenario.plant, pt.spin, pt.bandwidth_hz)
    return _loop_matrix(A, B, controller_gain(pt), pt, method)


def frozen_zoh_jacobian(pt: LoopPoint, method: str = "control") -> np.ndarray:
    """The naive discretization: ZOH of the frozen plant (no ``-S(omega_e) eta`` term).

    In eq:mat's coordinates at ``t = 0`` (``xi`` inertial, ``dw`` body; closed by ``K`` this
    is :func:`pdav.analysis.linear.floquet.full_A`, a test checks it) the attitude row is
    ``xi_dot = R dw`` with ``R`` frozen at ``I``: the frame in which the torque is held does
    not turn with the body. Not a correct model of the sampled loop; it shows what is lost.
    """
    A, B = body_plant_model(pt.scenario.plant, pt.spin, pt.bandwidth_hz)
    A = A.copy()
    A[:3, :3] = 0.0
    return _loop_matrix(A, B, controller_gain(pt), pt, method)


def reduced(M: np.ndarray) -> np.ndarray:
    """``M`` without ``eta_3`` (row and column 2): the neutral mode of the symmetry.

    ``M e_eta3 = e_eta3`` (a turn about the pointing axis stays a turn), so ``M`` is block
    triangular in ``(eta_3, rest)`` and the rest's eigenvalues are those of this matrix.
    Leading axes batch (``(..., N, N)``).
    """
    keep = [i for i in range(M.shape[-1]) if i != 2]
    return M[..., keep, :][..., :, keep]


def symmetry_residual(M: np.ndarray) -> float:
    """``max |M e_eta3 - e_eta3|``: how exactly the neutral mode is neutral."""
    e = np.zeros(M.shape[0])
    e[2] = 1.0
    return float(np.max(np.abs(M @ e - e)))


def spectral_radius(M: np.ndarray) -> float:
    """Largest ``|mu|`` of the one-sample Jacobian, the neutral symmetry mode removed."""
    return float(np.max(np.abs(np.linalg.eigvals(reduced(M)))))
