"""The sampled PDAV loop as one compiled loop per trajectory (scalar-and-tuple source).

:mod:`pdav.integrate.sampled_kernels` compiles this text with Numba; ``rkmk4_step`` below is
a placeholder that the build rebinds to :func:`pdav.integrate.kernel_source.rkmk4_step`
over the held-command vector field :func:`pdav.model.equations.held_omega_dot`. The
semantics are those of :mod:`pdav.integrate.sampled` (``docs/implementation.md``); that
module's JAX form of the same period (kept for autodiff of the one-sample map) is pinned to
this one by ``tests/test_sampled_kernels.py``.

Parameters travel as flat float64 arrays: ``act = (w_b, rate, limit_x, limit_y,
limit_z)`` (``inf``: none), ``sens = (bias_x, bias_y, bias_z, sigma_gyro, range,
sigma_attitude)``, ``lay = (lag, slew, n_buffer, split, m1, m2)`` as integers, ``timing
= (T, f)``: the period and the delay's fraction of it (s).
"""

from __future__ import annotations

from math import isfinite, nan

import numpy as np

from pdav.model.equations import (
    actuator_axis,
    clip,
    control_torque,
    errors,
    expm,
    gyro_reading,
    mm,
    reference,
)

__all__ = [
    "hold",
    "sample_state",
    "sample_command",
    "actuator_period",
    "fill_nan",
    "sampled_run",
    "sampled_rows",
]


def rkmk4_step(t, R, w, h, args):  # rebound per build: RKMK4 over held_omega_dot
    raise NotImplementedError


def hold(R, w, z, c, duration, steps, plant, act, lag, slew):
    """The true plant for ``duration`` s under the held command ``c`` from the actuator state
    ``z``: ``steps`` RKMK4 steps of ``duration / steps``, so that steps land on the hold's
    ends. Returns ``(R, w)`` (the actuator's state at the end: :func:`actuator_period`)."""
    h = duration / steps
    args = (plant, z, c, act, lag, slew)
    for i in range(steps):
        R, w, _ = rkmk4_step(i * h, R, w, h, args)
    return R, w


def sample_state(k, R, w, ref, r_start, gains, T, o_R, o_w, o_psi, o_ew):
    """Row ``k`` of the state outputs: the true state and eq:psi, eq:eo against the reference
    at ``t_k = k T``. Returns that reference ``(r_d, q_d, q_d_dot, om_d, om_d_dot)``."""
    rs = reference(k * T, ref, r_start)
    err = errors(R, w, rs[0], rs[1], rs[2], rs[3], rs[4], gains)
    o_psi[k] = err[0]
    for j in range(9):
        o_R[k, j] = R[j]
    for j in range(3):
        o_w[k, j] = w[j]
        o_ew[k, j] = err[4][j]
    return rs


def sample_command(R, w, nk, sens, model, gains, rs):
    """``(u, w_m)``: eq:u computed from the state measured at ``t_k`` (the sample's noise
    ``nk``, ``sens`` as :mod:`pdav.integrate.sampled_source` says) and the gyro reading."""
    sig_a = sens[5]
    R_m = mm(R, expm((sig_a * nk[3], sig_a * nk[4], sig_a * nk[5])))
    w_m = gyro_reading(w, (sens[0], sens[1], sens[2]), sens[3], (nk[0], nk[1], nk[2]), sens[4])
    return control_torque(model, gains, R_m, w_m, rs[0], rs[1], rs[2], rs[3], rs[4])[0], w_m  # eq:u


def actuator_period(z, c0, c1, split, T, f, w_b, rate, limit, lag, slew):
    """One axis of the actuator over a period from its state ``z`` at ``t_k``, under ``c0``
    and, from ``t_k + f`` (``split``), ``c1``: ``(tau, z_f, peak, z_end)``, the torque on
    the body at ``t_k``, the state at ``t_k + f`` (``z`` without a split), the largest
    ``|torque|`` over the period (the actuator moves monotonically toward each held command,
    so the extremes are at ``t_k``, ``t_k + f`` and ``t_{k+1}``) and the state at ``t_{k+1}``."""
    tau = clip(actuator_axis(z, c0, 0.0, w_b, rate, lag, slew), limit)
    if split:
        z_f = actuator_axis(z, c0, f, w_b, rate, lag, slew)
        # at t_k + f the next command takes over
        peak = max(abs(tau), abs(clip(actuator_axis(z_f, c1, 0.0, w_b, rate, lag, slew), limit)))
        z_end = actuator_axis(z_f, c1, T - f, w_b, rate, lag, slew)
    else:
        z_f = z
        peak = abs(tau)
        z_end = actuator_axis(z, c0, T, w_b, rate, lag, slew)
    # and at the period's end, before the next sample's command
    peak = max(peak, abs(clip(actuator_axis(z_end, c1, 0.0, w_b, rate, lag, slew), limit)))
    return tau, z_f, peak, z_end


def sampled_run(
    R0,
    w0,
    plant,
    model,
    gains,
    ref,
    r_start,
    act,
    sens,
    lay,
    timing,
    noise,
    o_R,
    o_w,
    o_psi,
    o_ew,
    o_u,
    o_tau,
    o_tpk,
    o_wm,
):
    """One run of the sampled loop over ``noise.shape[0]`` periods, written into the outputs.

    At each ``t_k = k T`` (``k = 0..n``): ``o_R`` (n+1, 9) and ``o_w`` (n+1, 3) the true state,
    ``o_psi`` (n+1,) and ``o_ew`` (n+1, 3) eq:psi and eq:eo against the reference at
    ``t_k``; for ``k < n``: ``o_u`` the command eq:u computed from the measured state,
    ``o_tau`` the torque on the body at ``t_k``, ``o_tpk`` the largest ``|torque|`` per axis
    over ``[t_k, t_{k+1}]`` (the actuator moves monotonically toward each held command, so
    the extremes are at ``t_k``, ``t_k + f`` and ``t_{k+1}``), ``o_wm`` the gyro reading. A run whose
    state stops being finite is filled with NaN from there on. Returns the samples done.
    """
    n = noise.shape[0]
    T, f = timing[0], timing[1]
    lag, slew, nbuf, split, m1, m2 = lay[0] > 0, lay[1] > 0, lay[2], lay[3] > 0, lay[4], lay[5]
    buf = np.zeros((nbuf + 1, 3))  # the commands in flight, oldest first; the last slot is u_k
    R = (R0[0], R0[1], R0[2], R0[3], R0[4], R0[5], R0[6], R0[7], R0[8])
    w = (w0[0], w0[1], w0[2])
    z = (0.0, 0.0, 0.0)
    for k in range(n + 1):
        if not (isfinite(w[0]) and isfinite(w[1]) and isfinite(w[2])):
            fill_nan(k, o_R, o_w, o_psi, o_ew, o_u, o_tau, o_tpk, o_wm)
            return k
        rs = sample_state(k, R, w, ref, r_start, gains, T, o_R, o_w, o_psi, o_ew)
        if k == n:
            break
        u, w_m = sample_command(R, w, noise[k], sens, model, gains, rs)
        for j in range(3):
            buf[nbuf, j] = u[j]
            o_u[k, j] = u[j]
            o_wm[k, j] = w_m[j]
        c0 = (buf[0, 0], buf[0, 1], buf[0, 2])
        c1 = (buf[1, 0], buf[1, 1], buf[1, 2]) if split else c0
        a0 = actuator_period(z[0], c0[0], c1[0], split, T, f, act[0], act[1], act[2], lag, slew)
        a1 = actuator_period(z[1], c0[1], c1[1], split, T, f, act[0], act[1], act[3], lag, slew)
        a2 = actuator_period(z[2], c0[2], c1[2], split, T, f, act[0], act[1], act[4], lag, slew)
        for j, a in enumerate((a0, a1, a2)):
            o_tau[k, j] = a[0]
            o_tpk[k, j] = a[2]
        if split:
            R, w = hold(R, w, z, c0, f, m1, plant, act, lag, slew)
            R, w = hold(R, w, (a0[1], a1[1], a2[1]), c1, T - f, m2, plant, act, lag, slew)
        else:
            R, w = hold(R, w, z, c0, T, m2, plant, act, lag, slew)
        z = (a0[3], a1[3], a2[3])
        for i in range(nbuf):
            for j in range(3):
                buf[i, j] = buf[i + 1, j]
    return n


def fill_nan(k, o_R, o_w, o_psi, o_ew, o_u, o_tau, o_tpk, o_wm):
    o_R[k:] = nan
    o_w[k:] = nan
    o_psi[k:] = nan
    o_ew[k:] = nan
    o_u[k:] = nan
    o_tau[k:] = nan
    o_tpk[k:] = nan
    o_wm[k:] = nan


def sampled_rows(
    R0,
    w0,
    plant,
    model,
    gains,
    ref,
    r_start,
    act,
    sens,
    lay,
    timing,
    noise,
    o_R,
    o_w,
    o_psi,
    o_ew,
    o_u,
    o_tau,
    o_tpk,
    o_wm,
    done,
):
    """:func:`sampled_run` for every row ``b`` of the inputs (each its own parameters and
    noise) into row ``b`` of the outputs; ``done[b]`` the samples each completed."""
    for b in range(R0.shape[0]):
        done[b] = sampled_run(
            R0[b],
            w0[b],
            plant[b],
            model[b],
            gains[b],
            ref[b],
            r_start[b],
            act[b],
            sens[b],
            lay[b],
            timing[b],
            noise[b],
            o_R[b],
            o_w[b],
            o_psi[b],
            o_ew[b],
            o_u[b],
            o_tau[b],
            o_tpk[b],
            o_wm[b],
        )
