"""Linear stability of the sampled PDAV loop at the desired equilibrium (issue 14, issue 15 item 4).

The sampled loop (:mod:`pdav.integrate.sampled`) keeps the spinning equilibrium: there the
command is the constant body torque ``u_e`` (zero for the paper's plant), and a constant held
in the body is what the zero-order hold gives. The body turns ``omega_d T`` per sample, so
in inertial coordinates the one-sample map changes from sample to sample; in the body chart
``R = R_e(t) exp(S(eta))``, ``omega = omega_e + dw`` (:func:`pdav.analysis.linear.floquet.perturb`)
it does not, because the loop is invariant under ``R -> Rz(a) R`` (DESIGN item 7). The state
of the map at ``t_k`` is ``x = (eta, dw, buffer, z)``: the commands in flight (a delay of
``n T + f`` needs ``ceil(delay / T)`` of them) and the actuator lag (3 states, if any).

Two independent computations of its Jacobian ``M``:

1. :func:`exact_jacobian`: ``jax.jacfwd`` of the exact one-sample map, the true plant
   (:func:`pdav.model.plant.omega_dot`) integrated with RKMK4 under the held torque and the
   command from :func:`pdav.model.control.control_torque` at the sample (the same
   :func:`pdav.integrate.sampled.period_map` the simulation runs);
2. :func:`zoh_jacobian`: the zero-order-hold discretization (python-control
   ``sample_system(..., method="zoh")``, or the ``expm`` of ``[[A, B], [0, 0]]``) of the
   body-frame linear plant (:func:`body_plant_model`: eq:eom_1 differentiated, without the
   controller, the hold or the integrator), closed with the controller's gain ``K = du/dx``
   at the sample.

Linearizing the exact map and discretizing the linearized plant commute, so the two agree to
the integrator's error (about 1e-10). ``eta_3`` (a turn about the pointing axis) is mapped
to itself exactly, the neutral eigenvalue 1 of the symmetry: it is removed (row and column)
and the spectral radius of the rest decides stability. What does differ is a hold written
in the wrong frame: the frozen plant (eq:mat's chart, ``xi`` inertial, ``dw`` body, frozen
at ``t = 0``; closed by the same gain it is :func:`pdav.analysis.linear.floquet.full_A`) lacks the
chart's rotation ``-S(omega_e) eta``: it holds the torque in a frame that does not turn
with the body, which turns ``omega_d T`` per sample (0.7 rad at the paper's critical
rate). Its ZOH (:func:`frozen_zoh_jacobian`) gives a critical rate 3.7 times too high for
the paper; it is reported beside the others as the error of discretizing that model.

The actuator's rate limit and saturation are inactive at the equilibrium (zero rate, torque
``u_e`` inside the limit), so the linearization sees the lag only; noise and bias are off
(a bias moves the equilibrium). The gyro range is not modelled here:
:func:`pdav.model.implementation.implementation_warnings` flags a range below the spin.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache, partial

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
import xarray as xr
from jax import Array

from pdav import so3
from pdav.errors import ParameterError
from pdav.integrate.sampled import HoldLayout, actuator_arrays, hold_layout, period_map
from pdav.model.arrays import PlantArrays, gain_arrays, pack_gains, pack_plant, plant_arrays
from pdav.model.backends import numpy_backend
from pdav.model.control import control_torque
from pdav.model.equilibria import constant_reference
from pdav.model.implementation import MAX_DELAY_PERIODS, Actuator, Implementation
from pdav.model.params import Plant, Scenario
from pdav.model.plant import omega_dot

__all__ = [
    "LoopPoint",
    "loop_point",
    "exact_jacobian",
    "exact_jacobian_fd",
    "body_plant_model",
    "controller_gain",
    "zoh_jacobian",
    "frozen_zoh_jacobian",
    "reduced",
    "spectral_radius",
    "critical_sample_rate",
    "max_delay",
    "min_actuator_bandwidth",
    "SamplingResult",
    "sampling_analysis",
    "SamplingSweep",
    "sampling_sweep",
    "step_scenario",
    "confirm_boundary",
    "symmetry_residual",
]

_E3 = np.array([0.0, 0.0, 1.0])
#: RKMK4 steps per period keep ``h * max rate <= _H_RATE``: RK4's relative error per step is
#: then about ``_H_RATE^5 / 120 = 3e-11``, far below the 0.5 % the critical rate needs.
_H_RATE = 0.02
#: At least this many steps, so that every rate from the scan's start down to the paper's
#: critical rate shares one step count, hence one compilation (each costs seconds).
_MIN_STEPS = 128
_H_LAG = 0.2


@dataclass(frozen=True)
class LoopPoint:
    """One configuration of the sampled loop to linearize: the desired equilibrium at spin
    ``spin`` (rad/s), sample rate (Hz), delay (s) and actuator lag (Hz, ``None``: ideal)."""

    scenario: Scenario
    spin: float
    sample_rate: float
    delay: float = 0.0
    bandwidth_hz: float | None = None

    @property
    def period(self) -> float:
        return 1.0 / self.sample_rate

    @property
    def implementation(self) -> Implementation:
        return Implementation(sample_rate=self.sample_rate, delay=self.delay)

    @property
    def actuator(self) -> Actuator | None:
        return None if self.bandwidth_hz is None else Actuator(bandwidth_hz=self.bandwidth_hz)

    def max_rate(self) -> float:
        """The fastest rate of the loop without the lag (1/s): spin, gains, gravity."""
        g = self.scenario.gains
        p = self.scenario.plant
        pend = math.sqrt(abs(p.mass * p.gravity * p.arm) / float(np.min(np.linalg.eigvalsh(p.J))))
        return max(abs(self.spin), g.gamma, g.Lambda / g.eta, pend, 1.0)

    def steps(self) -> int:
        """RKMK4 steps per period (a power of two, so few distinct compilations).

        The lag's torque is a closed-form exponential the steps only sample, so it needs
        ``h w_b <= _H_LAG`` (RK4 error of a decaying exponential ``(h w_b)^5 / 120``).
        """
        n = max(_MIN_STEPS, math.ceil(self.period * self.max_rate() / _H_RATE))
        if self.bandwidth_hz is not None:
            n = max(n, math.ceil(self.period * 2.0 * math.pi * self.bandwidth_hz / _H_LAG))
        return 1 << (n - 1).bit_length()

    def layout(self, steps: int | None = None) -> HoldLayout:
        return hold_layout(self.implementation, self.actuator, self.steps() if steps is None else steps)


def loop_point(
    sc: Scenario,
    *,
    spin: float | None = None,
    sample_rate: float | None = None,
    delay: float | None = None,
    bandwidth_hz: float | None = None,
) -> LoopPoint:
    """The :class:`LoopPoint` of ``sc``; each keyword overrides the scenario's value."""
    impl = sc.implementation
    w = float(sc.reference.spin if spin is None else spin)
    if not math.isfinite(w) or w == 0.0:
        raise ParameterError("spin", spin, "must be a finite, nonzero rate in rad/s")
    fs = sample_rate if sample_rate is not None else (impl.sample_rate if impl is not None else None)
    if fs is None:
        raise ParameterError("sample_rate", None, "give one: the scenario has no [implementation] section")
    d = delay if delay is not None else (impl.delay if impl is not None else 0.0)
    bw = bandwidth_hz
    if bw is None and sc.actuator is not None:
        bw = sc.actuator.bandwidth_hz
    Implementation(sample_rate=fs, delay=d)  # validates
    if bw is not None:
        Actuator(bandwidth_hz=bw)
    return LoopPoint(sc, w, float(fs), float(d), None if bw is None else float(bw))


def _consts(pt: LoopPoint):
    sc = pt.scenario
    return (
        plant_arrays(sc.plant),
        plant_arrays(sc.controller_plant),
        gain_arrays(sc.gains),
        constant_reference(pt.spin),
        jnp.asarray(pt.spin),
        actuator_arrays(pt.actuator),
    )


def _state_size(lay: HoldLayout) -> int:
    return 6 + 3 * lay.n_buffer + (3 if lay.lag else 0)


def _chart_map(x: Array, consts, T: Array, f: Array, lay: HoldLayout) -> Array:
    """The one-sample map in the body chart, ``x_k -> x_{k+1}`` (see the module docstring)."""
    plant, model, gains, ref, spin, act = consts
    nb = lay.n_buffer
    w_e = spin * jnp.asarray(_E3)
    R = so3.expm_so3(x[:3])  # R_e(0) = I on the desired branch
    w = w_e + x[3:6]
    buf = x[6 : 6 + 3 * nb].reshape(nb, 3)
    u, _ = control_torque(model, gains, R, w, ref)  # eq:u at the sample
    z = x[6 + 3 * nb :] if lay.lag else jnp.zeros(3)
    R1, w1, z1, buf1 = period_map(plant, R, w, z, buf, u, T, f, act, lay)
    re_t = so3.expm_so3(T * w_e)  # R_e(T)
    eta1 = so3.vee(so3.matmul(re_t.T, R1))  # first-order chart, enough for the Jacobian
    parts = [eta1, w1 - w_e, buf1.reshape(-1)]
    if lay.lag:
        parts.append(z1)
    return jnp.concatenate(parts)


@lru_cache(maxsize=64)
def _equilibrium_command(sc: Scenario, spin: float) -> np.ndarray:
    """``u_e``: eq:u at the spinning equilibrium ``(R = I, omega = spin e3)`` with the
    constant reference, by the NumPy backend of the one model source (an eager JAX call
    costs ~50 ms; a sweep asks for it hundreds of times)."""
    nb = numpy_backend()
    eye = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    w_e = (0.0, 0.0, float(spin))
    zero = (0.0, 0.0, 0.0)
    model = pack_plant(plant_arrays(sc.controller_plant))
    gains = pack_gains(gain_arrays(sc.gains))
    u, _ = nb.control_torque(model, gains, eye, w_e, eye, (0.0, 0.0, 1.0), zero, w_e, zero)  # eq:u
    u_e = np.array([float(c) for c in u])
    u_e.flags.writeable = False
    return u_e


def _equilibrium_state(pt: LoopPoint, lay: HoldLayout) -> np.ndarray:
    """The fixed point: zero chart offsets, every buffered command and the lag at ``u_e``."""
    u_e = _equilibrium_command(pt.scenario, pt.spin)
    parts = [np.zeros(6), np.tile(u_e, lay.n_buffer)]
    if lay.lag:
        parts.append(u_e)
    return np.concatenate(parts)


@partial(jax.jit, static_argnames=("lay",))
def _jac(x0, consts, T, f, lay: HoldLayout):
    return jax.jacfwd(_chart_map)(x0, consts, T, f, lay), _chart_map(x0, consts, T, f, lay) - x0


_map = jax.jit(_chart_map, static_argnames=("lay",))


def _lin_layout(pt: LoopPoint, steps: int | None) -> HoldLayout:
    # small signals never reach the rate limit or the torque limit: the lag alone. With a
    # delay fraction each sub-interval gets the full step count, so the layout (a static
    # argument: one compilation each) does not change with the delay being bisected
    lay = pt.layout(steps)
    if lay.split:
        lay = lay._replace(m1=lay.m1 + lay.m2, m2=lay.m1 + lay.m2)
    return lay._replace(rate=False)


def exact_jacobian(pt: LoopPoint, steps: int | None = None) -> tuple[np.ndarray, float]:
    """``(M, residual)``: Jacobian of the exact one-sample map at the equilibrium by autodiff,
    and ``max |F(x_e) - x_e|`` (how well ``x_e`` is a fixed point; 0 to rounding for a
    perfect model, not for a mismatched one)."""
    lay = _lin_layout(pt, steps)
    x0 = _equilibrium_state(pt, lay)
    n, f = pt.implementation.delay_periods
    M, res = _jac(jnp.asarray(x0), _consts(pt), jnp.asarray(pt.period), jnp.asarray(f), lay)
    return np.asarray(M), float(np.max(np.abs(np.asarray(res))))


def exact_jacobian_fd(pt: LoopPoint, steps: int | None = None, rel_step: float = 1e-6) -> np.ndarray:
    """The same Jacobian by central differences of the same map (the autodiff check).

    Steps: ``rel_step`` rad in ``eta``, ``rel_step * |spin|`` rad/s in ``dw``, ``rel_step *
    max(max |K|, |u_e|)`` N m in commands and lag: truncation error second order in them,
    rounding about ``1e-16 / rel_step``.
    """
    lay = _lin_layout(pt, steps)
    x0 = _equilibrium_state(pt, lay)
    _, f = pt.implementation.delay_periods
    consts, T = _consts(pt), jnp.asarray(pt.period)
    fmap = partial(_map, lay=lay)
    n = x0.size
    # a command step the size of what an eta step of rel_step commands (K ~ 60 N m/rad for
    # the paper): a smaller one drowns in the rounding of omega = omega_e + dw
    k_max = float(np.max(np.abs(controller_gain(pt))))
    scale = np.full(n, rel_step * max(k_max, float(np.max(np.abs(x0[6:]), initial=0.0))))
    scale[:3] = rel_step
    scale[3:6] = rel_step * max(abs(pt.spin), 1.0)
    cols = []
    for i in range(n):
        e = np.zeros(n)
        e[i] = scale[i]
        plus = np.asarray(fmap(jnp.asarray(x0 + e), consts, T, jnp.asarray(f)))
        minus = np.asarray(fmap(jnp.asarray(x0 - e), consts, T, jnp.asarray(f)))
        cols.append((plus - minus) / (2.0 * scale[i]))
    return np.array(cols).T


# --------------------------------------------------------------------------------------
# The independent computation: ZOH of the body-frame linear plant
# --------------------------------------------------------------------------------------


@jax.jit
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


@jax.jit
def _gain(model, gains, ref, spin):
    def u_of(x):
        return control_torque(model, gains, so3.expm_so3(x[:3]), spin * jnp.asarray(_E3) + x[3:], ref)[0]

    return jax.jacfwd(u_of)(jnp.zeros(6))


@lru_cache(maxsize=64)
def _controller_gain(sc: Scenario, spin: float) -> np.ndarray:
    _, model, gains, ref, w, _ = _consts(LoopPoint(sc, spin, 1.0))
    k = np.array(_gain(model, gains, ref, w))
    k.flags.writeable = False
    return k


def controller_gain(pt: LoopPoint) -> np.ndarray:
    """``K = du/d(eta, dw)`` (3x6) of eq:u at the equilibrium, in the body chart (autodiff;
    it does not depend on the sample rate, delay or actuator, so it is kept per scenario
    and spin)."""
    return _controller_gain(pt.scenario, pt.spin).copy()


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


def _loop_matrix(A, B, K, pt: LoopPoint, method: str) -> np.ndarray:
    """The discrete loop ``X_{k+1} = M X_k``, ``X = (x, buffer)``, in :func:`_chart_map`'s order."""
    lay = pt.layout(1 if pt.delay == 0.0 else 2)
    n, f = pt.implementation.delay_periods
    T = pt.period
    nx, nb = A.shape[0], lay.n_buffer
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
        P1, G1 = _zoh(A, B, f, method)
        P2, G2 = _zoh(A, B, T - f, method)
        x_next = P2 @ (P1 @ sel_x + G1 @ cmd[0]) + G2 @ cmd[1]
    else:
        P, G = _zoh(A, B, T, method)
        x_next = P @ sel_x + G @ cmd[0]
    rows = [x_next[:6]] + cmd[1:] + ([x_next[6:]] if nx > 6 else [])
    return np.vstack(rows)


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
    """
    keep = [i for i in range(M.shape[0]) if i != 2]
    return M[np.ix_(keep, keep)]


def symmetry_residual(M: np.ndarray) -> float:
    """``max |M e_eta3 - e_eta3|``: how exactly the neutral mode is neutral."""
    e = np.zeros(M.shape[0])
    e[2] = 1.0
    return float(np.max(np.abs(M @ e - e)))


def spectral_radius(M: np.ndarray) -> float:
    """Largest ``|mu|`` of the one-sample Jacobian, the neutral symmetry mode removed."""
    return float(np.max(np.abs(np.linalg.eigvals(reduced(M)))))


def _radius_fn(kind: str) -> Callable[[LoopPoint], float]:
    if kind == "exact":
        return lambda pt: spectral_radius(exact_jacobian(pt)[0])
    if kind == "zoh":
        return lambda pt: spectral_radius(zoh_jacobian(pt, "expm"))
    if kind == "control":
        return lambda pt: spectral_radius(zoh_jacobian(pt, "control"))
    if kind == "frozen":
        return lambda pt: spectral_radius(frozen_zoh_jacobian(pt, "expm"))
    raise ParameterError("method", kind, "must be 'exact', 'zoh', 'control' or 'frozen'")


def _scan(radius: Callable[[float], float], start: float, step: Callable[[float], float], limit: float):
    """``(good, bad)``: the last stable and the first unstable value of ``x = start,
    step(start), ...`` (``bad = None`` if none is unstable before passing ``limit``);
    ``(None, None)`` if ``start`` is unstable."""
    if radius(start) >= 1.0:
        return None, None
    good, x = start, start
    down = step(start) < start
    while (down and x > limit) or (not down and x < limit):
        x = step(x)
        if radius(x) >= 1.0:
            return good, x
        good = x
    return good, None


def _boundary(
    radius: Callable[[float], float],
    start: float,
    step: Callable[[float], float],
    limit: float,
    rtol: float,
    fast: Callable[[float], float] | None = None,
) -> float | None:
    """Scan from ``start`` while stable (radius < 1), then bisect between the last stable
    and the first unstable value to ``rtol`` (geometrically when both are positive).

    ``fast``: a cheaper radius for the scan (the ZOH of the linear model, which agrees with
    the exact map to 1e-9); the bracket it gives is confirmed with ``radius`` (else the scan
    is redone with ``radius``) and the bisection uses ``radius`` alone. ``None`` if every
    value up to ``limit`` is stable, NaN if ``start`` is not.
    """
    good, bad = _scan(fast or radius, start, step, limit)
    if fast is not None and good is not None:
        if radius(good) >= 1.0 or (bad is not None and radius(bad) < 1.0):
            good, bad = _scan(radius, start, step, limit)
    if good is None:
        return math.nan
    if bad is None:
        return None
    while abs(bad - good) > rtol * abs(good):
        mid = math.sqrt(good * bad) if good > 0.0 and bad > 0.0 else 0.5 * (good + bad)
        if radius(mid) >= 1.0:
            bad = mid
        else:
            good = mid
    return math.sqrt(good * bad) if good > 0.0 and bad > 0.0 else 0.5 * (good + bad)


def _start_rate(pt: LoopPoint) -> float:
    return 50.0 * pt.max_rate() / (2.0 * math.pi)


def critical_sample_rate(pt: LoopPoint, method: str = "exact", rtol: float = 1e-5) -> float:
    """The critical ZOH rate (Hz): below it the loop is unstable, above it stable.

    Scans down from ``50 max_rate / (2 pi)`` by factors 0.85 until the radius reaches 1,
    then bisects; the boundary is the highest rate with an unstable neighbour below, so
    isolated stable islands at lower rates do not count. With a delay, the delay in seconds
    is held fixed while the rate changes (capped at the allowed number of periods). NaN if
    the loop is unstable even at the start rate, 0 if stable down to 1e-3 of it.
    """

    def at(kind: str) -> Callable[[float], float]:
        r = _radius_fn(kind)

        def f(fs: float) -> float:
            d = min(pt.delay, 0.999 * MAX_DELAY_PERIODS / fs)
            return r(dataclasses.replace(pt, sample_rate=fs, delay=d))

        return f

    start = _start_rate(pt)
    fast = at("zoh") if method == "exact" else None
    out = _boundary(at(method), start, lambda x: 0.85 * x, 1e-3 * start, rtol, fast)
    return 0.0 if out is None else out


def max_delay(pt: LoopPoint, method: str = "exact", rtol: float = 1e-5) -> float:
    """The largest delay (s) with the loop stable at ``pt``'s rate and actuator (bisection
    from zero up, in steps of T/20); ``MAX_DELAY_PERIODS T`` if stable throughout, NaN if
    unstable without delay."""
    T = pt.period

    def at(kind: str) -> Callable[[float], float]:
        r = _radius_fn(kind)
        return lambda d: r(dataclasses.replace(pt, delay=d))

    fast = at("zoh") if method == "exact" else None
    top = MAX_DELAY_PERIODS * T * (1.0 - 1e-6)
    out = _boundary(at(method), 0.0, lambda d: min(d + T / 20.0, top), top - T / 40.0, rtol, fast)
    return top if out is None else out


def min_actuator_bandwidth(pt: LoopPoint, method: str = "exact", rtol: float = 1e-5) -> float:
    """The lowest lag corner (Hz) with the loop stable at ``pt``'s rate and delay; 0 if
    stable down to 1e-4 of the start, NaN if unstable even with the start's lag, whose time
    constant is ``T / 20`` (a corner of ``20 sample_rate / (2 pi)``, 3.2x the rate)."""

    def at(kind: str) -> Callable[[float], float]:
        r = _radius_fn(kind)
        return lambda bw: r(dataclasses.replace(pt, bandwidth_hz=bw))

    start = 20.0 * pt.sample_rate / (2.0 * math.pi)
    fast = at("zoh") if method == "exact" else None
    out = _boundary(at(method), start, lambda x: 0.8 * x, 1e-4 * start, rtol, fast)
    return 0.0 if out is None else out


# --------------------------------------------------------------------------------------
# Confirmation by nonlinear simulation
# --------------------------------------------------------------------------------------

#: fewest samples simulated on each side of a boundary, and RKMK4 steps per sample there
CONFIRM_SAMPLES = 64
CONFIRM_STEPS = 48


def step_scenario(pt: LoopPoint, sample_rate: float, degrees: float = 1.0) -> Scenario:
    """The loop of ``pt`` at ``sample_rate`` (Hz), started ``degrees`` off the spinning
    equilibrium about ``e1`` with a constant reference (a step with a long hold). Noise,
    bias, rate and torque limits off, as in the linearization; the delay and lag kept."""
    sc = pt.scenario
    ref = dataclasses.replace(sc.reference, segments=(), hold=1e3, spin=pt.spin)
    d = min(pt.delay, 0.999 * MAX_DELAY_PERIODS / sample_rate)
    return dataclasses.replace(
        sc,
        reference=ref,
        initial=dataclasses.replace(
            sc.initial, rotation_vector=(math.radians(degrees), 0.0, 0.0), omega=(0.0, 0.0, pt.spin)
        ),
        implementation=Implementation(sample_rate=sample_rate, delay=d),
        actuator=pt.actuator,
        sensors=None,
    )


def confirm_boundary(pt: LoopPoint, critical_hz: float, factors: tuple[float, float] = (0.8, 1.2)):
    """Simulate a 1-degree step at ``factors`` times ``critical_hz``; returns
    ``(diverged_below, converged_above)``.

    Diverged: ``Psi`` ends above 10 times its start (or stops being finite); converged:
    below 1e-3 of it. The run lasts long enough for the linear prediction to pass these
    by a wide margin, ``Psi ~ rho^(2k)`` reaching ``1e-4`` or ``1e4`` and twice that (a
    transient can grow first: the map is not normal), at least :data:`CONFIRM_SAMPLES`
    samples, rounded up to a power of two (each length compiles once).
    """
    from pdav.integrate.sampled_loop import simulate_sampled

    out = []
    for fct in factors:
        fs = fct * critical_hz
        rho = spectral_radius(exact_jacobian(dataclasses.replace(pt, sample_rate=fs))[0])
        need = 2.0 * math.log(1e4) / (2.0 * max(abs(math.log(rho)), 1e-3))
        n = 1 << (max(CONFIRM_SAMPLES, min(4096, math.ceil(need))) - 1).bit_length()
        res = simulate_sampled(step_scenario(pt, fs), duration=n / fs, steps_per_sample=CONFIRM_STEPS)
        ratio = res.Psi[-1] / res.Psi[0]
        out.append(bool(not np.isfinite(ratio) or ratio > 10.0) if fct < 1.0 else bool(ratio < 1e-3))
    return tuple(out)


# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SamplingResult:
    """Linear stability of the sampled loop at one spin (rates in Hz, times in s).

    ``critical_sample_rate_hz`` by the exact map, ``critical_zoh_hz`` by python-control's
    ZOH of the body-frame model (the independent check) and ``critical_frozen_zoh_hz`` by
    the ZOH of the paper's frozen plant (a wrong model, shown for the difference), each with
    the scenario's delay and lag. At the scenario's ``sample_rate_hz`` (``None`` without an
    ``[implementation]`` section): ``spectral_radius``, ``stable``, the exact map's
    ``fd_rel_error`` (autodiff against central differences) and ``zoh_rel_error`` (exact
    against ZOH Jacobian), ``fixed_point_residual``. ``max_delay_s`` and
    ``min_actuator_bandwidth_hz`` with the others fixed (``None`` where not relevant).
    ``confirmed_below``/``confirmed_above``: a simulated 1-degree step diverges at 0.8x and
    converges at 1.2x the critical rate (:func:`confirm_boundary`; ``None``: not run).
    """

    spin: float
    critical_sample_rate_hz: float
    critical_zoh_hz: float
    critical_frozen_zoh_hz: float
    delay_s: float
    bandwidth_hz: float | None
    sample_rate_hz: float | None
    spectral_radius: float | None
    stable: bool | None
    fd_rel_error: float | None
    zoh_rel_error: float | None
    fixed_point_residual: float | None
    max_delay_s: float | None
    min_actuator_bandwidth_hz: float | None
    continuous_exponents: tuple[float, float]
    nutation_hz: float
    confirmed_below: bool | None = None
    confirmed_above: bool | None = None
    warnings: tuple[str, ...] = ()

    @property
    def zoh_agreement(self) -> float:
        """Relative difference of the exact and the ZOH critical rates."""
        return abs(self.critical_sample_rate_hz - self.critical_zoh_hz) / self.critical_zoh_hz

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["zoh_agreement"] = self.zoh_agreement
        d["warnings"] = list(self.warnings)
        d["continuous_exponents"] = list(self.continuous_exponents)
        return d


def _nutation_hz(sc: Scenario, spin: float) -> float:
    from pdav.analysis.linear.frequency import nutation_estimate

    return float(nutation_estimate(sc, spin).nutation_hz)


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """``max |a - b| / max |b|`` with the state scaled to ``(eta, dw / spin, ...)``."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _scaled(M: np.ndarray, spin: float, u_scale: float) -> np.ndarray:
    s = np.ones(M.shape[0])
    s[3:6] = max(abs(spin), 1.0)
    s[6:] = u_scale
    return M * s[None, :] / s[:, None]


def sampling_analysis(
    sc: Scenario,
    spin: float | None = None,
    *,
    check: bool = True,
    confirm: bool = True,
    critical: tuple[float, float, float] | None = None,
) -> SamplingResult:
    """Everything ``pdav sampling`` reports for the scenario at ``spin`` (rad/s).

    The critical rates are computed with the scenario's delay and lag (none by default),
    unless ``critical`` gives them (Hz: exact, ZOH, frozen ZOH; e.g. from a
    :func:`sampling_sweep` entry at this spin, the same computation). With ``check``, the
    exact Jacobian at the scenario's rate is compared with central differences and with the
    ZOH Jacobian; with ``confirm``, the critical rate is checked by simulation on both sides
    (:func:`confirm_boundary`).
    """
    from pdav.model.implementation import implementation_warnings

    w = float(sc.reference.spin if spin is None else spin)
    impl = sc.implementation
    fs0 = impl.sample_rate if impl is not None else 1.0
    base = loop_point(sc, spin=w, sample_rate=fs0)
    g = sc.gains
    if critical is None:
        critical = tuple(critical_sample_rate(base, kind) for kind in ("exact", "control", "frozen"))
    crit, crit_zoh, crit_frozen = critical
    rad = stable = fd_err = zoh_err = resid = dmax = bwmin = None
    if impl is not None:
        M, resid = exact_jacobian(base)
        rad = spectral_radius(M)
        stable = bool(rad < 1.0)
        if check:
            uscale = 1.0 / float(np.max(np.abs(controller_gain(base))))
            Ms = _scaled(M, w, 1.0 / uscale)
            fd_err = _rel_err(_scaled(exact_jacobian_fd(base), w, 1.0 / uscale), Ms)
            zoh_err = _rel_err(_scaled(zoh_jacobian(base, "control"), w, 1.0 / uscale), Ms)
        dmax = max_delay(base)
        if base.bandwidth_hz is not None:
            bwmin = min_actuator_bandwidth(base)
    below = above = None
    if confirm and crit > 0.0 and math.isfinite(crit):
        below, above = confirm_boundary(base, crit)
    return SamplingResult(
        spin=w,
        critical_sample_rate_hz=crit,
        critical_zoh_hz=crit_zoh,
        critical_frozen_zoh_hz=crit_frozen,
        delay_s=base.delay,
        bandwidth_hz=base.bandwidth_hz,
        sample_rate_hz=None if impl is None else impl.sample_rate,
        spectral_radius=rad,
        stable=stable,
        fd_rel_error=fd_err,
        zoh_rel_error=zoh_err,
        fixed_point_residual=resid,
        max_delay_s=dmax,
        min_actuator_bandwidth_hz=bwmin,
        continuous_exponents=(-g.Lambda / g.eta, -g.gamma),
        nutation_hz=_nutation_hz(sc, w),
        confirmed_below=below,
        confirmed_above=above,
        warnings=tuple(implementation_warnings(sc)),
    )


@dataclass(frozen=True)
class SamplingSweep:
    """Critical ZOH rate against the spin (Hz against rad/s), with the ZOH check, the
    frozen-model ZOH, the nutation estimate (Hz) and the continuous exponents (1/s)."""

    spins: np.ndarray
    critical_hz: np.ndarray
    critical_zoh_hz: np.ndarray
    critical_frozen_zoh_hz: np.ndarray
    nutation_hz: np.ndarray
    continuous_exponents: tuple[float, float]
    delay_s: float
    bandwidth_hz: float | None
    confirmed_below: np.ndarray | None = None
    confirmed_above: np.ndarray | None = None

    @property
    def confirmed(self) -> bool | None:
        """Whether every boundary was confirmed on both sides (``None``: not run)."""
        if self.confirmed_below is None:
            return None
        return bool(np.all(self.confirmed_below) and np.all(self.confirmed_above))

    def to_dict(self) -> dict:
        return {
            "omega_d": self.spins,
            "confirmed_below": self.confirmed_below,
            "confirmed_above": self.confirmed_above,
            "confirmed": self.confirmed,
            "critical_sample_rate_hz": self.critical_hz,
            "critical_zoh_hz": self.critical_zoh_hz,
            "critical_frozen_zoh_hz": self.critical_frozen_zoh_hz,
            "nutation_hz": self.nutation_hz,
            "continuous_exponents": list(self.continuous_exponents),
            "delay_s": self.delay_s,
            "bandwidth_hz": self.bandwidth_hz,
        }

    def to_xarray(self) -> xr.Dataset:
        return xr.Dataset(
            {
                "critical_sample_rate_hz": (("omega_d",), self.critical_hz),
                "critical_zoh_hz": (("omega_d",), self.critical_zoh_hz),
                "critical_frozen_zoh_hz": (("omega_d",), self.critical_frozen_zoh_hz),
                "nutation_hz": (("omega_d",), self.nutation_hz),
            },
            coords={"omega_d": self.spins},
            attrs={
                "exponent_sliding": self.continuous_exponents[0],
                "exponent_gamma": self.continuous_exponents[1],
                "delay_s": self.delay_s,
                "bandwidth_hz": -1.0 if self.bandwidth_hz is None else self.bandwidth_hz,
            },
        )


def sampling_sweep(
    sc: Scenario,
    spins: Sequence[float],
    *,
    confirm: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> SamplingSweep:
    """:func:`critical_sample_rate` (exact, ZOH, frozen ZOH) at every spin (rad/s); with
    ``confirm``, each boundary is checked by simulation (:func:`confirm_boundary`)."""
    w = np.asarray(list(spins), dtype=float)
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w == 0.0):
        raise ParameterError("spins", list(spins), "must be a non-empty list of finite, nonzero rates")
    fs0 = sc.implementation.sample_rate if sc.implementation is not None else 1.0
    out = np.zeros((4, w.size))
    conf = np.zeros((2, w.size), dtype=bool)
    for k, s in enumerate(w):
        pt = loop_point(sc, spin=float(s), sample_rate=fs0)
        out[0, k] = critical_sample_rate(pt, "exact")
        out[1, k] = critical_sample_rate(pt, "control")
        out[2, k] = critical_sample_rate(pt, "frozen")
        out[3, k] = _nutation_hz(sc, float(s))
        if confirm and out[0, k] > 0.0 and math.isfinite(out[0, k]):
            conf[:, k] = confirm_boundary(pt, float(out[0, k]))
        if progress is not None:
            progress(k + 1, w.size)
    g = sc.gains
    pt = loop_point(sc, spin=float(w[0]), sample_rate=fs0)
    return SamplingSweep(
        w, out[0], out[1], out[2], out[3], (-g.Lambda / g.eta, -g.gamma), pt.delay, pt.bandwidth_hz,
        conf[0] if confirm else None, conf[1] if confirm else None,
    )  # fmt: skip
