"""The sampled PDAV loop: zero-order hold, delay, actuator, gyro (issue 14; JAX).

One sample period ``[t_k, t_{k+1})`` of the loop (semantics in
:mod:`pdav.model.implementation` and ``docs/implementation.md``):

1. the controller reads ``R_m = R exp(S(n_a))`` and ``omega_m = clip(omega + bias + n_g,
   +-range)`` at ``t_k``, evaluates the reference at ``t_k`` and computes ``u_k`` by eq:u
   with its plant model (:func:`pdav.model.control.control_torque`);
2. with ``delay = n T + f`` (``0 <= f < T``), the actuator command is ``u_{k-n-1}`` on
   ``[t_k, t_k + f)`` and ``u_{k-n}`` on ``[t_k + f, t_{k+1})`` (zero for negative
   indices), so the loop carries the last ``ceil(delay / T)`` commands in a buffer;
3. the actuator state ``z`` obeys ``z_dot = clip(w_b (c - z), +-rate_limit)`` per axis with
   ``c`` the held command; with ``c`` constant on each sub-interval this has a closed form
   (:func:`actuator_state`), so ``z`` is never integrated numerically; the body torque is
   ``clip(z, +-torque_limit)``;
4. the true plant (:func:`pdav.model.plant.omega_dot`) is integrated with RKMK4
   (:func:`pdav.integrate.lie_rk.rkmk4_step`) on each sub-interval with a step that divides
   it, so steps land on ``t_k`` and on ``t_k + f`` and the held torque is smooth within
   every step: the method keeps its 4th order (a test checks it). A saturation or
   rate-limit corner inside a step lowers the order of that one step only.

:func:`period_map` is that period as a pure function (used by
:mod:`pdav.analysis.sampled.sampling` for the exact one-sample map and its Jacobian);
:func:`simulate_sampled` runs it with ``lax.scan`` over a whole manoeuvre.
"""

from __future__ import annotations

import time
from functools import lru_cache, partial
from typing import Any, NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav import so3
from pdav.integrate.lie_rk import rkmk4_step
from pdav.integrate.sampled_layout import (
    SAMPLED_ENGINES,
    HoldLayout,
    SampledEngine,
    actuator_vector,
    default_steps_per_sample,
    hold_layout,
    sensor_vector,
)
from pdav.model.arrays import PlantArrays
from pdav.model.backends import jax_backend
from pdav.model.closed_loop import loop_arrays
from pdav.model.control import control_torque, errors
from pdav.model.implementation import Actuator, noise_samples
from pdav.model.params import Scenario
from pdav.model.plant import omega_dot
from pdav.model.reference import reference_state

__all__ = [
    "ActuatorArrays",
    "HoldLayout",
    "actuator_arrays",
    "hold_layout",
    "actuator_state",
    "held_flow",
    "held_period",
    "period_map",
    "run_jax",
    "default_steps_per_sample",
    "SampledEngine",
    "SAMPLED_ENGINES",
]


class ActuatorArrays(NamedTuple):
    """The actuator as arrays: lag corner ``w_b`` (rad/s), rate limit (N m/s), torque limit
    (3,) N m; ``inf`` where the scenario sets no limit."""

    w_b: Array
    rate: Array
    limit: Array


def actuator_arrays(act: Actuator | None, bandwidth_hz: float | None = None) -> ActuatorArrays:
    """:class:`ActuatorArrays` of ``act`` (``None``: ideal); ``bandwidth_hz`` overrides its lag
    (:func:`pdav.integrate.sampled_loop.actuator_vector`, as the kernels read it)."""
    v = jnp.asarray(actuator_vector(act, bandwidth_hz))
    return ActuatorArrays(v[0], v[1], v[2:5])


def actuator_state(z0: Array, c: Array, s: Array, act: ActuatorArrays, lay: HoldLayout) -> Array:
    """``z(s)`` of ``z_dot = clip(w_b (c - z), +-rate)``, ``z(0) = z0``, ``c`` held (per axis).

    The closed form :func:`pdav.model.equations.actuator_axis` of the one model source,
    element-wise over the three axes (the Numba kernel compiles the same text).
    """
    return jax_backend().actuator_axis(z0, c, s, act.w_b, act.rate, lay.lag, lay.rate)


def held_flow(
    plant: PlantArrays,
    R: Array,  # noqa: N803
    w: Array,
    z0: Array,
    c: Array,
    duration: Array,
    steps: int,
    act: ActuatorArrays,
    lay: HoldLayout,
):
    """The true plant under the held command ``c`` for ``duration`` s: ``(R, w, z)`` at the end.

    ``steps`` RKMK4 steps of ``duration / steps``; the vector field is eq:eom_1 alone
    (:func:`pdav.model.plant.omega_dot`) with the torque ``clip(z(s), +-limit)``.
    """
    R, w = _holds(plant, R, w, (z0,), (c,), (duration,), (steps,), act, lay)  # noqa: N806
    return R, w, actuator_state(z0, c, duration, act, lay)


def _holds(plant, R, w, z0s, cs, durations, steps, act, lay: HoldLayout):  # noqa: N803
    """``(R, w)`` after the holds ``(z0s[j], cs[j])`` for ``durations[j]`` s in ``steps[j]``
    RKMK4 steps each, one after the other, in ONE loop: a step selects its hold's
    command, actuator start, step size and time from its index. Two loops would give XLA two
    copies of the loop body to compile (the one-sample map's Jacobian took 6 s to compile
    with two, issue 21 item 7); the arithmetic of each step is the same either way.

    ``steps``: Python ints (a ``lax.scan`` of static length), or traced integers (a
    ``fori_loop`` whose trip count is data, so that one compilation serves every step count
    and split: the one-sample map's Jacobian, :mod:`pdav.analysis.sampled.sampled_map`); a
    hold of 0 steps is skipped."""
    static = all(isinstance(m, int) for m in steps)
    if static:
        starts = np.cumsum((0,) + tuple(steps))  # step index where each hold begins (static)
        hs = [d / m for d, m in zip(durations, steps, strict=True)]
        begins = [float(a) for a in starts[:-1]]
    else:
        starts = jnp.cumsum(jnp.asarray((0,) + tuple(steps)))
        hs = [d / jnp.maximum(m, 1) for d, m in zip(durations, steps, strict=True)]
        begins = [a.astype(float) for a in starts[:-1]]

    def pick(i, values):  # values[j] for the hold that step i is in
        out = values[-1]
        for j in range(len(values) - 2, -1, -1):
            out = jnp.where(i < starts[j + 1], values[j], out)
        return out

    def body(carry, _):
        i, R, w = carry  # noqa: N806
        h = pick(i, hs)
        s0 = pick(i, [(i - a) * hj for a, hj in zip(begins, hs, strict=True)])
        z0, c = pick(i, z0s), pick(i, cs)

        def field(s, R, w):  # noqa: N803
            tau = jax_backend().clip(actuator_state(z0, c, s, act, lay), act.limit)
            return omega_dot(plant, R, w, tau), None  # eq:eom_1

        R1, w1, _ = rkmk4_step(field, s0, R, w, h)  # noqa: N806
        return (i + 1.0, R1, w1), None

    init = (jnp.asarray(0.0), R, w)
    if static:
        (_, R, w), _ = jax.lax.scan(body, init, None, length=int(starts[-1]))  # noqa: N806
    else:
        _, R, w = jax.lax.fori_loop(0, starts[-1], lambda _, c: body(c, None)[0], init)  # noqa: N806
    return R, w


def held_period(
    plant: PlantArrays,
    R: Array,  # noqa: N803
    w: Array,
    z: Array,
    c_a: Array,
    c_b: Array,
    T: Array,  # noqa: N803
    f: Array,
    steps: tuple[Any, Any],
    act: ActuatorArrays,
    lay: HoldLayout,
    lagged: Array | None = None,
):
    """One sample period of the true plant with ``c_a`` held on ``[0, f)`` and ``c_b`` on
    ``[f, T)``, in ``steps = (m1, m2)`` RKMK4 steps: ``(R, w, z)`` at ``T``.

    With traced ``steps`` (:func:`_holds`), ``f = 0`` and ``m1 = 0`` is the period without a
    split (``c_b`` throughout, ``z`` untouched at ``f``): one compilation serves both.

    ``lagged`` (a traced bool, with ``lay.lag`` and no rate limit): ``False`` takes the lag
    out exactly, so that one compilation serves loops with and without it (the one-sample
    map's Jacobian). Each hold's actuator then starts at its own command, and
    ``c - (c - c) e^(-w_b s)`` is ``c`` and its derivative ``dc``, bit for bit the ideal
    actuator's torque (XLA compiles the larger program around it differently, so the map
    moves by rounding: 6e-16 relative at most over 21 loop points); ``w_b`` is set finite
    (``inf * 0`` at ``s = 0`` would be NaN). The ``z`` returned is then meaningless."""
    if lagged is not None:
        assert lay.lag and not lay.rate, "lagged needs the lag's closed form without a rate limit"
        act = act._replace(w_b=jnp.where(lagged, act.w_b, 1.0))
        z = jnp.where(lagged, z, c_a)
    z_f = actuator_state(z, c_a, f, act, lay)
    if not all(isinstance(m, int) for m in steps):
        z_f = jnp.where(f > 0.0, z_f, z)  # c_a - (c_a - z) e^0 is z only to rounding
    if lagged is not None:
        z_f = jnp.where(lagged, z_f, c_b)
    R, w = _holds(plant, R, w, (z, z_f), (c_a, c_b), (f, T - f), steps, act, lay)  # noqa: N806
    return R, w, actuator_state(z_f, c_b, T - f, act, lay)


def period_map(
    plant: PlantArrays,
    R: Array,  # noqa: N803
    w: Array,
    z: Array,
    buf: Array,
    u: Array,
    T: Array,
    f: Array,
    act: ActuatorArrays,
    lay: HoldLayout,
):
    """One sample period from ``t_k`` given this sample's command ``u = u_k``.

    ``buf`` (``n_buffer``, 3): the commands in flight, oldest first (``u_{k-n_buffer}`` ..
    ``u_{k-1}``); ``f`` the delay's fraction of a period (s). Returns ``(R, w, z, buf)`` at
    ``t_{k+1}``.
    """
    cmds = jnp.concatenate([buf, u[None, :]], axis=0)
    if lay.split:  # cmds[0] on [0, f), cmds[1] on [f, T)
        R, w, z = held_period(plant, R, w, z, cmds[0], cmds[1], T, f, (lay.m1, lay.m2), act, lay)  # noqa: N806
    else:
        R, w, z = held_flow(plant, R, w, z, cmds[0], T, lay.m2, act, lay)  # noqa: N806
    return R, w, z, cmds[1:]


@partial(jit, static_argnames=("lay", "n_samples"))
def _run(la, act, sens, R0, w0, noise, T, f, lay: HoldLayout, n_samples: int):  # noqa: N803
    bias, sig_g, rng, sig_a = sens

    def sample(carry, inp):
        k, R, w, z, buf = carry  # noqa: N806
        t_k = k * T
        n = inp
        R_m = so3.matmul(R, so3.expm_so3(sig_a * n[3:]))  # noqa: N806
        w_m = jnp.stack(jax_backend().gyro_reading(w, bias, sig_g, n[:3], rng))
        ref = reference_state(la.ref, t_k)
        u, _ = control_torque(la.model, la.gains, R_m, w_m, ref)  # eq:u at the sample
        c0 = buf[0] if lay.n_buffer > 0 else u
        tau0 = jax_backend().clip(actuator_state(z, c0, 0.0, act, lay), act.limit)
        err = errors(R, w, ref, la.gains)
        R1, w1, z1, buf1 = period_map(la.plant, R, w, z, buf, u, T, f, act, lay)  # noqa: N806
        # the largest |torque| over the period: at t_k, t_k + f and t_{k+1} (the actuator
        # moves monotonically toward each held command)
        clip = jax_backend().clip
        peak = jnp.abs(tau0)
        c_last = c0
        if lay.split:
            c_last = buf[1] if lay.n_buffer > 1 else u
            z_f = actuator_state(z, c0, f, act, lay)
            peak = jnp.maximum(peak, jnp.abs(clip(actuator_state(z_f, c_last, 0.0, act, lay), act.limit)))
        peak = jnp.maximum(peak, jnp.abs(clip(actuator_state(z1, c_last, 0.0, act, lay), act.limit)))
        return (k + 1, R1, w1, z1, buf1), (R, w, err.Psi, err.e_omega, u, tau0, peak, w_m)

    init = (jnp.asarray(0.0), R0, w0, jnp.zeros(3), jnp.zeros((lay.n_buffer, 3)))
    (k, R, w, z, _), out = jax.lax.scan(sample, init, noise, length=n_samples)  # noqa: N806
    ref = reference_state(la.ref, k * T)
    err = errors(R, w, ref, la.gains)
    return out, (R, w, err.Psi, err.e_omega)


def run_jax(sc: Scenario, n: int, lay: HoldLayout) -> dict[str, Any]:
    """``n`` periods of ``sc``'s sampled loop by the ``lax.scan``: the fields of a
    :class:`~pdav.integrate.sampled_loop.SampledResult` but its scenario and step count
    (what :func:`~pdav.integrate.sampled_loop.simulate_sampled` with ``engine="jax"`` runs)."""
    from pdav.integrate.simulate import initial_state

    impl = sc.sampled_implementation
    v = jnp.asarray(sensor_vector(sc.sensors, impl.sample_rate))
    sens_arr = (v[:3], v[3], v[4], v[5])  # bias, sigma_gyro, range, sigma_attitude
    noise = jnp.asarray(noise_samples(sc.sensors, n))
    R0, w0 = initial_state(sc)
    args = (loop_arrays(sc), actuator_arrays(sc.actuator), sens_arr, jnp.asarray(R0), jnp.asarray(w0), noise,
            jnp.asarray(impl.period), jnp.asarray(impl.delay_periods[1]))  # fmt: skip
    compiled = _compiled(lay, n, _shapes(args))
    tic = time.perf_counter()
    out, last = compiled(*args)
    jax.block_until_ready(last)
    wall = time.perf_counter() - tic
    R, w, psi, e_w, u, tau, tpk, w_m = (np.asarray(x) for x in out)
    R_n, w_n, psi_n, e_n = (np.asarray(x) for x in last)
    return dict(
        t=np.arange(n + 1) * impl.period,
        R=np.concatenate([R, R_n[None]]),
        omega=np.concatenate([w, w_n[None]]),
        Psi=np.concatenate([psi, [psi_n]]),
        e_omega=np.concatenate([e_w, e_n[None]]),
        u=u,
        torque=tau,
        torque_peak=tpk,
        omega_meas=w_m,
        wall_time=wall,
    )


def _shapes(args):
    """The abstract signature of ``args`` (hashable): what a compilation depends on."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    return tree, tuple((leaf.shape, str(leaf.dtype)) for leaf in leaves)


@lru_cache(maxsize=16)
def _compiled(lay: HoldLayout, n: int, shapes):
    """:func:`_run` compiled ahead of time for one layout, length and signature (cached, so
    that wall times exclude compilation and repeated runs do not compile again)."""
    tree, leaves = shapes
    abstract = jax.tree_util.tree_unflatten(tree, [jax.ShapeDtypeStruct(s, d) for s, d in leaves])
    return _run.lower(*abstract, lay=lay, n_samples=n).compile()
