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

__all__ = ["hold", "fill_nan", "sampled_run", "sampled_rows"]


def rkmk4_step(t, R, w, h, args):  # rebound per build: RKMK4 over held_omega_dot
    raise NotImplementedError


def hold(R, w, z, c, duration, steps, plant, act, lag, slew):
    """The true plant for ``duration`` s under the held command ``c``: ``steps`` RKMK4 steps
    of ``duration / steps``, so that steps land on the hold's ends. Returns ``(R, w, z)``."""
    h = duration / steps
    args = (plant, z, c, act, lag, slew)
    for i in range(steps):
        R, w, _ = rkmk4_step(i * h, R, w, h, args)
    w_b, rate = act[0], act[1]
    z1 = (
        actuator_axis(z[0], c[0], duration, w_b, rate, lag, slew),
        actuator_axis(z[1], c[1], duration, w_b, rate, lag, slew),
        actuator_axis(z[2], c[2], duration, w_b, rate, lag, slew),
    )
    return R, w, z1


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
    bias = (sens[0], sens[1], sens[2])
    sig_g, rng, sig_a = sens[3], sens[4], sens[5]
    buf = np.zeros((nbuf + 1, 3))  # the commands in flight, oldest first; the last slot is u_k
    R = (R0[0], R0[1], R0[2], R0[3], R0[4], R0[5], R0[6], R0[7], R0[8])
    w = (w0[0], w0[1], w0[2])
    z = (0.0, 0.0, 0.0)
    w_b, rate = act[0], act[1]
    for k in range(n + 1):
        if not (isfinite(w[0]) and isfinite(w[1]) and isfinite(w[2])):
            fill_nan(k, o_R, o_w, o_psi, o_ew, o_u, o_tau, o_tpk, o_wm)
            return k
        r_d, q_d, q_d_dot, om_d, om_d_dot = reference(k * T, ref, r_start)
        err = errors(R, w, r_d, q_d, q_d_dot, om_d, om_d_dot, gains)
        o_psi[k] = err[0]
        for j in range(9):
            o_R[k, j] = R[j]
        for j in range(3):
            o_w[k, j] = w[j]
            o_ew[k, j] = err[4][j]
        if k == n:
            break
        nk = noise[k]
        R_m = mm(R, expm((sig_a * nk[3], sig_a * nk[4], sig_a * nk[5])))
        w_m = gyro_reading(w, bias, sig_g, (nk[0], nk[1], nk[2]), rng)
        u = control_torque(model, gains, R_m, w_m, r_d, q_d, q_d_dot, om_d, om_d_dot)[0]  # eq:u
        for j in range(3):
            buf[nbuf, j] = u[j]
            o_u[k, j] = u[j]
            o_wm[k, j] = w_m[j]
            # the torque at t_k: the oldest command in flight through the actuator at s = 0
            o_tau[k, j] = clip(actuator_axis(z[j], buf[0, j], 0.0, w_b, rate, lag, slew), act[2 + j])
        c0 = (buf[0, 0], buf[0, 1], buf[0, 2])
        if split:
            R, w, z = hold(R, w, z, c0, f, m1, plant, act, lag, slew)
            c1 = (buf[1, 0], buf[1, 1], buf[1, 2])
            for j in range(3):  # at t_k + f the next command takes over
                tau_f = clip(actuator_axis(z[j], c1[j], 0.0, w_b, rate, lag, slew), act[2 + j])
                o_tpk[k, j] = max(abs(o_tau[k, j]), abs(tau_f))
            R, w, z = hold(R, w, z, c1, T - f, m2, plant, act, lag, slew)
        else:
            c1 = c0
            for j in range(3):
                o_tpk[k, j] = abs(o_tau[k, j])
            R, w, z = hold(R, w, z, c0, T, m2, plant, act, lag, slew)
        for j in range(3):  # and at the period's end, before the next sample's command
            tau_end = clip(actuator_axis(z[j], c1[j], 0.0, w_b, rate, lag, slew), act[2 + j])
            o_tpk[k, j] = max(o_tpk[k, j], abs(tau_end))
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
