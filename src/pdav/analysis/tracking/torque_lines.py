"""The analytic torque lines of a spinning, asymmetric body, with and without model mismatch.

Mismatch is stated by :class:`pdav.model.mismatch.Mismatch` (inertia, in-plane asymmetry and
centre-of-mass errors of the controller's model; a ``[mismatch]`` section in a scenario).

Torque lines (:func:`predict_torque`). If the body tracks the reference exactly, its motion
is the dynamically consistent reference (docs/design.md item 3): ``R_c(t) = R_p(t) Rz(psi(t))`` with
body rate ``omega_c`` whose spin component is ``omega_d``. The torque that motion needs is
eq:eom_1 solved for ``u`` with the *true* plant,

    u = J omega_c_dot + omega_c x J omega_c - M_p - S(d e3) F_p + S(d e3) m g R_c^T E3 + diag(c) omega_c.

Write in-plane body vectors as complex numbers ``v1 + i v2`` and ``J`` (with ``J13 = J23 = 0``)
as ``J v = Jbar v + kappa conj(v)``. The in-plane body rate ``w = W e^{-i psi}`` turns at the
spin (``W`` is the slow pointing rate), and eq:eom_1 splits exactly into

    co-rotating (e^{-i psi}):      U_co  = Jbar w_dot + i omega_3 (Jbar - J33) w + i m g d g_b
    counter-rotating (e^{+i psi}): U_ctr = kappa conj(w_dot - i omega_3 w)
    axial (e^{2 i psi}):           u3    = Im(kappa conj(w)^2) + J33 omega_3_dot

and the bearing friction ``diag(c) omega`` adds ``(c1 + c2)/2 w`` to the co-rotating part,
``(c1 - c2)/2 conj(w)`` to the counter-rotating one and ``c3 omega_3`` to ``u3``
(``g_b`` is the in-plane body components of ``E3``). Seen from the spinning body both in-plane
parts are lines at ``psi_dot / (2 pi)`` (the spin, ``omega_d / (2 pi)`` for the paper's
segments, whose axes keep ``q_d . E_k = 0``), the axial one at ``2 psi_dot / (2 pi)``, and
it exists only through the in-plane asymmetry ``kappa``: its amplitude is ``|kappa| |W|^2``.
Over one spin turn ``u1`` swings by ``|U_co + conj(U_ctr)|``, ``u2`` by ``|U_co - conj(U_ctr)|``,
``|u_perp|`` reaches ``|U_co| + |U_ctr|``; the maxima over the manoeuvre are the predicted
peak torques.

A mismatched controller (:func:`mismatch_response`) no longer moves the body exactly along
that path, and the feedback that keeps it close changes the torque at first order (a
controller that ignores ``kappa`` leaves out the counter-rotating ``U_ctr`` and its feedback
buys it back with a lag). With ``R = R_c exp(S(phi))`` (small body-frame error ``phi``) the
error vectors of eq:eq, eq:eo are ``e_q = phi_perp`` and ``e_omega = phi_dot`` to first order,
so with the consistent reference eq:S gives ``s = Lambda phi_perp + eta phi_dot`` and the
control law makes ``s_dot = -gamma s + eta d``, where the model error enters as

    omega_dot = a + d,   J_model d = dJ omega_dot + omega x dJ omega - d_ext,   dJ = J_model - J

(``a`` is eq:cld_1; the second equation is eq:u and eq:eom_1 rearranged exactly). Linearised
about the exact-tracking motion with ``omega ~ omega_d e3`` in the coupling terms, ``phi`` obeys
a 6-state linear time-invariant system driven by ``d`` along that motion; it is integrated
exactly for piecewise-linear input (``scipy.signal.lsim``), and the true plant's torque
change ``J dw_dot + dw x J w_c + w_c x J dw`` with ``dw = phi_dot + w_c x phi`` is added.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np

from pdav import so3
from pdav.analysis.tracking.metrics import amplitude_spectrum, find_peaks
from pdav.errors import ParameterError
from pdav.integrate.simulate import SimulationResult
from pdav.model.mismatch import Mismatch, apply_mismatch, inplane_asymmetry, model_plant
from pdav.model.params import Plant, Scenario
from pdav.model.reference import reference_arrays

__all__ = [
    "Mismatch",
    "model_plant",
    "apply_mismatch",
    "inplane_asymmetry",
    "IdealMotion",
    "ideal_motion",
    "MismatchResponse",
    "mismatch_response",
    "TorquePrediction",
    "predict_torque",
    "LineComparison",
    "compare_lines",
    "TorqueComparison",
    "compare_with_simulation",
]


class IdealMotion(NamedTuple):
    """The motion of exact tracking: the consistent reference (n samples; SI units)."""

    t: np.ndarray
    R: np.ndarray  # (n, 3, 3) body -> inertial
    omega: np.ndarray  # (n, 3) body rate, rad/s
    omega_dot: np.ndarray  # (n, 3) rad/s^2


def ideal_motion(sc: Scenario, t: np.ndarray) -> IdealMotion:
    """``R_c, omega_c, omega_c_dot`` of the dynamically consistent reference at times ``t`` (s).

    :func:`pdav.model.equations.reference` over NumPy (the one model source, element-wise
    over ``t``), in place of a jitted ``vmap`` of the JAX backend that compiled anew for every
    length of ``t`` (1-2 s each); the two agree to rounding (2e-14 in ``R``, 1e-12 rad/s^2 in
    ``omega_dot`` over the paper's 10 s)."""
    from pdav.model.arrays import pack_reference
    from pdav.model.backends import numpy_backend

    t = np.asarray(t, dtype=float)
    consistent = dataclasses.replace(sc.reference, kind="consistent")
    table, r_start = pack_reference(reference_arrays(consistent, np))
    r_d, _, _, om_d, om_d_dot = numpy_backend().reference(t, table, r_start)

    def stacked(parts) -> np.ndarray:
        return np.stack([np.broadcast_to(np.asarray(c, dtype=float), t.shape) for c in parts], axis=-1)

    return IdealMotion(t, stacked(r_d).reshape(*t.shape, 3, 3), stacked(om_d), stacked(om_d_dot))


_E3 = np.array([0.0, 0.0, 1.0])


def _ext(p: Plant, R: np.ndarray, w: np.ndarray) -> np.ndarray:
    """eq:eom_1's external torque ``M_p + S(d e3) F_p - S(d e3) m g R^T E3 - diag(c) omega``,
    body, N m, at attitudes ``R`` (n, 3, 3) and rates ``w`` (n, 3):
    :func:`pdav.model.equations.external_torque` over NumPy."""
    from pdav.model.arrays import pack_plant, plant_arrays
    from pdav.model.backends import numpy_backend

    R = np.asarray(R, dtype=float)
    Rt = tuple(R[:, i, j] for i in range(3) for j in range(3))
    wt = tuple(np.asarray(w, dtype=float)[:, i] for i in range(3))
    ext = numpy_backend().external_torque(pack_plant(plant_arrays(p)), Rt, wt)
    return np.stack(np.broadcast_arrays(*ext), axis=-1)


class MismatchResponse(NamedTuple):
    """First-order effect of the controller's model error along the exact-tracking motion.

    ``phi`` (n, 3) body-frame attitude error (rad), ``du`` (n, 3) torque change (N m),
    ``d`` (n, 3) the model-error acceleration that drives it (rad/s^2), ``poles`` (6,) of
    the error system (1/s). One pole is zero: eq:u regulates the spin rate but not the
    spin phase ``phi_3``, which integrates any axial model error, so the linearisation holds
    while ``phi_3`` stays small (below 2e-5 rad over the tested manoeuvres).
    """

    phi: np.ndarray
    du: np.ndarray
    d: np.ndarray
    poles: np.ndarray


def mismatch_response(sc: Scenario, t: np.ndarray, motion: IdealMotion | None = None) -> MismatchResponse:
    """Linear response of the tracking error and the torque to ``sc``'s model error (module doc).

    ``t`` must be increasing and evenly spaced (s). With a perfect model everything is zero.
    """
    p, mdl = sc.plant, sc.controller_plant
    m = ideal_motion(sc, t) if motion is None else motion
    w, wd = m.omega, m.omega_dot
    J, Jm = p.J, mdl.J
    dJ = Jm - J
    Jm_inv = np.linalg.inv(Jm)
    # J_model d = dJ omega_dot + omega x dJ omega - (ext_model - ext), along the motion
    d = (wd @ dJ.T + np.cross(w, w @ dJ.T) - (_ext(mdl, m.R, w) - _ext(p, m.R, w))) @ Jm_inv.T
    g = sc.gains
    k, gam = g.Lambda / g.eta, g.gamma
    om = sc.reference.spin * _E3
    W = np.asarray(so3.hat(om))
    Pp = np.diag([1.0, 1.0, 0.0])
    # s_dot = -gamma s + eta d with s = Lambda P phi + eta phi_dot (eq:S, eq:eq, eq:eo linearised)
    c1, c0 = k * Pp + gam * np.eye(3), gam * k * Pp
    # d's own dependence on the error (dw = phi_dot + omega x phi), with omega ~ omega_d e3
    # the friction error dC = C_model - C enters d as + J_model^-1 dC dw
    dC = np.diag(mdl.friction) - np.diag(p.friction)
    g1 = Jm_inv @ (dJ @ W - np.asarray(so3.hat(dJ @ om)) + W @ dJ + dC)
    g0 = Jm_inv @ (-np.asarray(so3.hat(dJ @ om)) @ W + W @ dJ @ W + dC @ W)
    L = np.linalg.solve(J, Jm)  # (I - J_model^-1 dJ)^-1
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-L @ (c0 - g0), -L @ (c1 - g1)]])
    B = np.vstack([np.zeros((3, 3)), L])
    n = len(m.t)
    if not np.any(d):
        z = np.zeros((n, 3))
        return MismatchResponse(z, z, d, np.linalg.eigvals(A))
    from scipy import signal as sps  # imported here: scipy.signal costs ~0.8 s at import

    _, _, x = sps.lsim(sps.StateSpace(A, B, np.eye(6), np.zeros((6, 3))), d, m.t)
    x = x.reshape(n, 6)
    phi, phi_dot = x[:, :3], x[:, 3:]
    phi_ddot = (x @ A.T)[:, 3:] + d @ B[3:].T
    dw = phi_dot + np.cross(w, phi)
    dw_dot = phi_ddot + np.cross(wd, phi) + np.cross(w, phi_dot)
    # the true plant's torque change (eq:eom_1 linearised), gravity through R^T E3 -> (1 - S(phi))
    du = (
        dw_dot @ J.T
        + np.cross(dw, w @ J.T)
        + np.cross(w, dw @ J.T)
        - p.mass * p.gravity * np.cross(p.arm * _E3, np.cross(phi, m.R[:, 2, :]))
        + dw * np.asarray(p.friction)
    )
    return MismatchResponse(phi, du, d, np.linalg.eigvals(A))


class TorquePrediction(NamedTuple):
    """Analytic torque of ``sc``'s manoeuvre and its spin harmonics (N m; Hz).

    ``u`` (n, 3) the prediction: ``u_exact`` (exact tracking, true plant) plus, for a
    mismatched controller, ``response.du`` (:func:`mismatch_response`). ``co``, ``counter``
    the complex in-plane envelopes ``U_co``, ``U_ctr`` of ``u_exact`` (n,); ``axial_2psi`` the
    amplitude ``|kappa| |w|^2`` of its ``2 psi`` line of ``u3`` (n,); ``spin_hz`` the in-plane
    line ``psi_dot/(2 pi)`` (n,), twice it the axial one; ``peak_components`` (3,) and
    ``peak_torque`` the predicted maxima: from the envelopes (a continuous maximum) with a
    perfect model, the largest sample of ``u`` otherwise.
    """

    t: np.ndarray
    u: np.ndarray
    u_exact: np.ndarray
    response: MismatchResponse | None
    co: np.ndarray
    counter: np.ndarray
    axial_2psi: np.ndarray
    spin_hz: np.ndarray
    peak_components: np.ndarray
    peak_torque: float


def predict_torque(sc: Scenario, t: np.ndarray, *, mismatch: bool = True) -> TorquePrediction:
    """The torque ``sc``'s manoeuvre needs from the true plant at times ``t`` (s; module doc).

    ``mismatch=False`` leaves out the controller-model correction (exact tracking only).
    Raises :class:`ParameterError` if ``J13`` or ``J23`` is nonzero (the harmonic split
    assumes ``e3`` is a principal axis).
    """
    p = sc.plant
    J = p.J
    if abs(J[0, 2]) > 1e-12 * abs(J[2, 2]) or abs(J[1, 2]) > 1e-12 * abs(J[2, 2]):
        raise ParameterError("inertia", p.inertia, "the torque-line prediction needs J13 = J23 = 0")
    m = ideal_motion(sc, t)
    w, wd = m.omega, m.omega_dot
    g_body = m.R[:, 2, :]  # R^T E3
    ext = _ext(p, m.R, w)
    u = wd @ J.T + np.cross(w, w @ J.T) - ext  # eq:eom_1 solved for u, true plant
    jbar, kappa, j33 = inplane_asymmetry(J)
    wc = w[:, 0] + 1j * w[:, 1]
    wdc = wd[:, 0] + 1j * wd[:, 1]
    gc = g_body[:, 0] + 1j * g_body[:, 1]
    co = jbar * wdc + 1j * w[:, 2] * (jbar - j33) * wc + 1j * p.mass * p.gravity * p.arm * gc
    fixed = np.asarray(p.propeller_torque) + np.cross(p.arm * _E3, np.asarray(p.thrust))
    co = co - (fixed[0] + 1j * fixed[1])  # a body-fixed torque is a constant, not a line
    c1, c2, c3 = p.friction  # diag(c) w = (c1 + c2)/2 w + (c1 - c2)/2 conj(w) in-plane
    co = co + 0.5 * (c1 + c2) * wc
    counter = kappa * np.conj(wdc - 1j * w[:, 2] * wc) + 0.5 * (c1 - c2) * np.conj(wc)
    axial = abs(kappa) * np.abs(wc) ** 2
    # w = W e^{-i psi} turns at psi_dot = omega_3 - (the pointing frame's own turn about q),
    # omega_d - c_k theta_dot for the consistent reference; omega_3 = omega_d is the carrier
    spin_hz = w[:, 2] / (2.0 * math.pi)
    response = None
    if mismatch and sc.controller_plant != p:
        response = mismatch_response(sc, t, m)
    if response is None:
        steady3 = j33 * wd[:, 2] + c3 * w[:, 2] - fixed[2]  # u3 but for its 2 psi line
        peak = np.array(
            [
                np.max(np.abs(co + np.conj(counter))),
                np.max(np.abs(co - np.conj(counter))),
                np.max(axial + np.abs(steady3)),
            ]
        )
        peak_norm = float(np.max(np.hypot(np.abs(co) + np.abs(counter), axial + np.abs(steady3))))
        u_pred = u
    else:
        u_pred = u + response.du
        peak = np.abs(u_pred).max(axis=0)
        peak_norm = float(np.linalg.norm(u_pred, axis=1).max())
    return TorquePrediction(m.t, u_pred, u, response, co, counter, axial, spin_hz, peak, peak_norm)


class LineComparison(NamedTuple):
    """Predicted and measured lines of one torque component, same window and interpolation."""

    name: str
    resolution_hz: float
    predicted: tuple  # ((hz, amplitude), ...) strongest first
    measured: tuple
    carrier_hz: float  # the analytic line: spin/(2 pi) (u1, u2) or 2 spin/(2 pi) (u3)


def compare_lines(
    t: np.ndarray, u_measured: np.ndarray, pred: TorquePrediction, fs: float, *, n: int = 2
) -> dict[str, LineComparison]:
    """Hann spectra of measured and predicted ``u1, u2, u3`` and their ``n`` strongest lines."""
    out = {}
    spin = float(np.median(pred.spin_hz))
    for i, name in enumerate(("u1", "u2", "u3")):
        f, a = amplitude_spectrum(u_measured[:, i], fs)
        fp, ap = amplitude_spectrum(pred.u[:, i], fs)
        out[name] = LineComparison(
            name=name,
            resolution_hz=fs / len(t),
            predicted=tuple((p.hz, p.amplitude) for p in find_peaks(fp, ap, n=n)),
            measured=tuple((p.hz, p.amplitude) for p in find_peaks(f, a, n=n)),
            carrier_hz=spin if i < 2 else 2.0 * spin,
        )
    return out


@dataclass(frozen=True)
class TorqueComparison:
    """Predicted against simulated torque (N m): lines, peaks per axis, the tracking it cost.

    ``peak_*_predicted`` hold the prediction (exact tracking plus the model-error response),
    ``exact_*`` the prediction without that response; ``tracking``: the run's max Psi% and
    max |e_omega3| (rad/s).
    """

    lines: Mapping[str, LineComparison]
    peak_torque_predicted: float
    peak_torque_simulated: float
    peak_components_predicted: tuple[float, float, float]
    peak_components_simulated: tuple[float, float, float]
    exact_peak_torque: float
    exact_peak_components: tuple[float, float, float]
    mismatch_response_poles: np.ndarray | None  # 1/s
    max_pointing_error_percent: float
    max_spin_error: float  # rad/s
    max_abs_torque_difference: tuple[float, float, float]

    def to_dict(self) -> dict:
        return {
            "lines": {k: v._asdict() for k, v in self.lines.items()},
            "peak_torque": {"predicted": self.peak_torque_predicted, "simulated": self.peak_torque_simulated},
            "peak_torque_components": {
                "predicted": list(self.peak_components_predicted),
                "simulated": list(self.peak_components_simulated),
            },
            "exact_tracking": {
                "peak_torque": self.exact_peak_torque,
                "peak_torque_components": list(self.exact_peak_components),
            },
            "mismatch_response_poles": self.mismatch_response_poles,
            "tracking": {
                "max_pointing_error_percent": self.max_pointing_error_percent,
                "max_spin_error": self.max_spin_error,
            },
            "max_abs_torque_difference": list(self.max_abs_torque_difference),
        }


def _triple(a) -> tuple[float, float, float]:
    return tuple(float(v) for v in np.asarray(a).ravel()[:3])  # type: ignore[return-value]


def compare_with_simulation(res: SimulationResult, *, n: int = 2) -> TorqueComparison:
    """Predicted against simulated torque: lines, peaks per axis, and the tracking it cost."""
    sc = res.scenario
    pred = predict_torque(sc, res.t)
    fs = sc.integrator.sample_rate
    lines = compare_lines(res.t, res.u, pred, fs, n=n)
    m = res.step_max
    exact = pred if pred.response is None else predict_torque(sc, res.t, mismatch=False)
    return TorqueComparison(
        lines=lines,
        peak_torque_predicted=float(pred.peak_torque),
        peak_torque_simulated=float(m[:, 5].max()),
        peak_components_predicted=_triple(pred.peak_components),
        peak_components_simulated=_triple(m[:, 2:5].max(axis=0)),
        exact_peak_torque=float(exact.peak_torque),
        exact_peak_components=_triple(exact.peak_components),
        mismatch_response_poles=None if pred.response is None else pred.response.poles,
        max_pointing_error_percent=float(100.0 * m[:, 0].max() / 2.0),
        max_spin_error=float(m[:, 1].max()),
        max_abs_torque_difference=_triple(np.abs(res.u - pred.u).max(axis=0)),
    )
