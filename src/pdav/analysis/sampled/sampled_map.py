"""The exact one-sample map of the sampled loop at the desired equilibrium, and its Jacobian
(autodiff through the RKMK4 holds of :func:`pdav.integrate.sampled.held_period` over the
inputs a period reads, assembled to the whole state; central differences of the whole map,
:func:`pdav.integrate.sampled.period_map`, as its check). Semantics:
:mod:`pdav.analysis.sampled.sampling`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache, partial

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit, jit_traced_cache

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav import so3
from pdav.errors import ParameterError
from pdav.integrate.sampled import HoldLayout, actuator_arrays, held_period, hold_layout, period_map
from pdav.model.arrays import gain_arrays, pack_gains, pack_plant, plant_arrays
from pdav.model.backends import numpy_backend
from pdav.model.control import control_torque
from pdav.model.equilibria import constant_reference
from pdav.model.implementation import MAX_STEPS_PER_SAMPLE, Actuator, Implementation, lag_steps
from pdav.model.params import MAX_SPIN, MIN_SPIN, Scenario

__all__ = ["LoopPoint", "loop_point", "exact_jacobian", "exact_jacobian_fd", "controller_gain"]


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

    def min_rate(self) -> float:
        """The slowest sample rate (Hz) an analysis resolves in at most
        :data:`~pdav.model.implementation.MAX_STEPS_PER_SAMPLE` steps per period."""
        return self.max_rate() / (_H_RATE * MAX_STEPS_PER_SAMPLE)

    def steps(self) -> int:
        """RKMK4 steps per period (a power of two, so few distinct compilations).

        The lag's torque is a closed-form exponential the steps only sample, so it needs
        ``h w_b <= _H_LAG`` (RK4 error of a decaying exponential ``(h w_b)^5 / 120``).
        """
        n = max(_MIN_STEPS, math.ceil(self.period * self.max_rate() / _H_RATE))
        if n > MAX_STEPS_PER_SAMPLE:  # bounded work (issue 27, item 8)
            least = self.min_rate()
            raise ParameterError(
                "sample_rate",
                self.sample_rate,
                f"is too slow to analyse: the loop's fastest rate, {self.max_rate():.4g} 1/s, needs {n:.2g} "
                f"steps per sample period; give at least {least:.3g} Hz",
            )
        if self.bandwidth_hz is not None:
            n = max(n, lag_steps(self.sample_rate, self.bandwidth_hz, _H_LAG))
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
    if not (math.isfinite(w) and MIN_SPIN <= abs(w) <= MAX_SPIN):
        raise ParameterError(
            "spin", w, f"must be of magnitude {MIN_SPIN:g} to {MAX_SPIN:g} rad/s, as a scenario's"
        )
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


def _core_map(v: Array, consts, T: Array, f: Array, b_is_u: Array, steps, lagged: Array):
    """The period's dynamics on the inputs it reads, whatever the delay and the lag:
    ``v = (eta, dw, c_a, c_b, z)`` -> ``(eta1, dw1, z1, u)``.

    ``c_a`` is held on ``[0, f)``, ``c_b`` on ``[f, T)`` (``f = 0`` and ``steps[0] = 0``: no
    split); ``b_is_u``: ``c_b`` is this sample's own command ``u`` (a delay under one period),
    so ``v``'s ``c_b`` is unused. Every buffered command but ``c_a`` and ``c_b`` only shifts,
    so :func:`exact_jacobian` assembles the whole map's Jacobian from this one's: its shape
    does not depend on the delay, the rate, the step count or the lag, which are data
    (``lagged`` False: the ideal actuator exactly, :func:`pdav.integrate.sampled.held_period`;
    ``z`` and ``z1`` are then unused), and one compilation serves every loop point.
    """
    plant, model, gains, ref, spin, act = consts
    lay = HoldLayout(lag=True, rate=False, n_buffer=0, split=True, m1=0, m2=0)  # actuator flags only
    w_e = spin * jnp.asarray(_E3)
    R = so3.expm_so3(v[:3])  # R_e(0) = I on the desired branch
    w = w_e + v[3:6]
    u, _ = control_torque(model, gains, R, w, ref)  # eq:u at the sample
    c_b = jnp.where(b_is_u, u, v[9:12])
    R1, w1, z1 = held_period(plant, R, w, v[12:15], v[6:9], c_b, T, f, steps, act, lay, lagged)
    eta1 = so3.vee(so3.matmul(so3.expm_so3(T * w_e).T, R1))  # first-order chart, enough for the Jacobian
    return jnp.concatenate([eta1, w1 - w_e, z1, u])


@jit_traced_cache  # traced once, on disk (tracing it: ~1 s a process)
def _jac(v0, consts, T, f, b_is_u, m1, m2, lagged):
    def both(v):
        y = _core_map(v, consts, T, f, b_is_u, (m1, m2), lagged)
        return y, y

    # the value as jacfwd's aux: computed in the same loop as the tangents (a second call
    # of the map would be a second copy of its loop for XLA to compile). One program with
    # and without the lag: the first pdav reproduce compiled both, 2.3-3 s each
    return jax.jacfwd(both, has_aux=True)(v0)


_map = jit(_chart_map, static_argnames=("lay",))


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
    perfect model, not for a mismatched one).

    Autodiff runs over :func:`_core_map` (the inputs the period reads); ``M`` is assembled
    from it: the buffer shifts (identity blocks), its newest slot takes ``u`` (the gain
    ``K``). :func:`exact_jacobian_fd` differentiates the whole map instead, the check."""
    lay = _lin_layout(pt, steps)
    x0 = _equilibrium_state(pt, lay)
    n, f = pt.implementation.delay_periods
    lag, nb = lay.lag, lay.n_buffer
    u_e = _equilibrium_command(pt.scenario, pt.spin)
    v0 = np.concatenate([np.zeros(6), u_e, u_e, u_e])  # z = u_e: the lag's fixed point (unused without)
    m1 = lay.m1 if lay.split else 0
    Jc, y = _jac(jnp.asarray(v0), _consts(pt), jnp.asarray(pt.period), jnp.asarray(f), jnp.asarray(n == 0),
                 jnp.asarray(m1), jnp.asarray(lay.m2), jnp.asarray(lag))  # fmt: skip
    Jc, y = np.asarray(Jc), np.asarray(y)
    ny = 9 if lag else 6  # the state's rows of Jc, (eta1, dw1[, z1]); its rows 9:12 are u
    Ju = Jc[9:12]  # noqa: N806
    big = x0.size
    first, last = np.arange(6), np.arange(big - 3, big)  # (eta, dw); z when lagged
    rows = np.concatenate([first, last]) if lag else first
    slot = [np.arange(6 + 3 * j, 9 + 3 * j) for j in range(nb)]  # buffer slot j, oldest first
    M = np.zeros((big, big))  # noqa: N806
    M[np.ix_(rows, first)] = Jc[:ny, :6]
    if lay.split:  # c_a = cmds[0], the oldest slot
        M[np.ix_(rows, slot[0])] += Jc[:ny, 6:9]
    if n > 0:  # c_b = cmds[1] with a split, cmds[0] without
        M[np.ix_(rows, slot[1 if lay.split else 0])] += Jc[:ny, 9:12]
    if lag:
        M[np.ix_(rows, last)] = Jc[:ny, 12:15]
    for j in range(nb - 1):  # buf1[j] = buf[j + 1]
        M[np.ix_(slot[j], slot[j + 1])] = np.eye(3)
    if nb:
        M[np.ix_(slot[-1], first)] = Ju[:, :6]  # buf1[-1] = u = u(eta, dw)
    # F(x_e) - x_e: the chart offsets, the newest slot (u - u_e; the others shift u_e), z
    res = [y[:6], *((y[9:12] - u_e,) if nb else ()), *((y[6:9] - u_e,) if lag else ())]
    return M, float(np.max(np.abs(np.concatenate(res))))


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


@jit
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
