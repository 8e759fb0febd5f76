"""RKMK4 loops over the one model source, in the same scalar-and-tuple form.

:mod:`pdav.integrate.compiled` builds these with Numba, once per vector field: the names
``field``, ``diag_zero``, ``diag_max``, ``N_DIAG`` and ``prange`` below are placeholders that
each build rebinds (the same mechanism as :mod:`pdav.model.backends`), so one text serves
the single-trajectory kernel with per-step torque maxima and the batched kernel with its
convergence reductions. ``field(t, R, w, args)`` returns ``(omega_dot, aux)``.

The method is the one of :func:`pdav.integrate.lie_rk.rkmk4_step` (JAX), written for
registers: the stages use ``R exp(S(u_i))``, the update ``R + R (exp(S(u)) - I)``; a test
pins the two to rounding.
"""

from __future__ import annotations

from math import isfinite

import numpy as np

from pdav.model.equations import axpy, dexpinv, expm, mm, scale, times_expm

__all__ = ["rkmk4_step", "run_chunk", "reduce_flow", "batch_chunk", "batch_final"]

N_DIAG = 1
prange = range  # a build may bind numba.prange; pdav's builds keep range (threads run chunks)


def field(t, R, w, args):  # rebound per build
    raise NotImplementedError


def diag_zero():  # rebound per build: the N_DIAG running maxima at a sample's start
    raise NotImplementedError


def diag_max(acc, aux):  # rebound per build: running maxima of |diagnostics| (in registers)
    raise NotImplementedError


def rkmk4_step(t, R, w, h, args):
    """One RKMK4 step of ``R_dot = R S(w)``, ``w_dot = field``: ``(R1, w1, aux at the start)``."""
    k1w, aux = field(t, R, w, args)
    k1u = w
    u2 = scale(0.5 * h, k1u)
    w2 = axpy(0.5 * h, k1w, w)
    k2w = field(t + 0.5 * h, mm(R, expm(u2)), w2, args)[0]
    k2u = dexpinv(u2, w2)
    u3 = scale(0.5 * h, k2u)
    w3 = axpy(0.5 * h, k2w, w)
    k3w = field(t + 0.5 * h, mm(R, expm(u3)), w3, args)[0]
    k3u = dexpinv(u3, w3)
    u4 = scale(h, k3u)
    w4 = axpy(h, k3w, w)
    k4w = field(t + h, mm(R, expm(u4)), w4, args)[0]
    k4u = dexpinv(u4, w4)
    s6 = h / 6.0
    du = scale(s6, axpy(2.0, k2u, axpy(2.0, k3u, axpy(1.0, k1u, k4u))))
    w1 = axpy(s6, axpy(2.0, k2w, axpy(2.0, k3w, axpy(1.0, k1w, k4w))), w)
    return times_expm(R, du), w1, aux


def run_chunk(t0, i0, R0, w0, h, n_samples, sps, args):
    """``n_samples`` sample intervals of ``sps`` steps from step index ``i0`` (time ``t0 + i h``).

    Returns ``(R (n, 9), w (n, 3), amax (n, N_DIAG))`` at the ends of the intervals, ``amax``
    the per-step maxima ``diag_max`` keeps over each interval. Stops after the first sample
    whose state is not finite (the outputs are then shorter).
    """
    R_out = np.empty((n_samples, 9))
    w_out = np.empty((n_samples, 3))
    a_out = np.zeros((n_samples, N_DIAG))
    R = (R0[0], R0[1], R0[2], R0[3], R0[4], R0[5], R0[6], R0[7], R0[8])
    w = (w0[0], w0[1], w0[2])
    i = i0
    for k in range(n_samples):
        acc = diag_zero()
        for _ in range(sps):
            R, w, aux = rkmk4_step(t0 + i * h, R, w, h, args)
            acc = diag_max(acc, aux)
            i += 1
        for j in range(N_DIAG):
            a_out[k, j] = acc[j]
        for j in range(9):
            R_out[k, j] = R[j]
        for j in range(3):
            w_out[k, j] = w[j]
        if not (isfinite(w[0]) and isfinite(w[1]) and isfinite(w[2])):
            return R_out[: k + 1], w_out[: k + 1], a_out[: k + 1]
    return R_out, w_out, a_out


def reduce_flow(red, i, aux, tol):
    """On-the-fly reductions of a flow: first step inside ``tol`` of the target, last step
    outside it, closest approach to the saddle and its step, max ``Psi``."""
    first, last_out, dmin, imin, psi_max = red
    d_des, d_anti, psi = aux
    inside = d_des < tol
    if first < 0 and inside:
        first = i
    if not inside:
        last_out = i
    if d_anti < dmin:
        dmin = d_anti
        imin = i
    if psi > psi_max:
        psi_max = psi
    return first, last_out, dmin, imin, psi_max


def batch_chunk(R, w, t0, i0, n_steps, h, tol, args, ired, fred):
    """Advance every row of ``R`` (B, 9), ``w`` (B, 3) by ``n_steps`` steps of ``h`` from step
    index ``i0`` (time ``t0 + i h``), in place, updating the reductions in place.

    ``ired`` (B, 3): first step inside ``tol``, last step outside, step of the closest
    saddle approach (``-1``: never); ``fred`` (B, 3): closest saddle distance, max ``Psi``,
    and (written by :func:`batch_final`) the final distance. Each trajectory is one loop
    with its state in registers and nothing stored per step; callers slice long horizons
    into several calls (an interrupt is then answered between slices).
    """
    for b in prange(R.shape[0]):
        Rb = (R[b, 0], R[b, 1], R[b, 2], R[b, 3], R[b, 4], R[b, 5], R[b, 6], R[b, 7], R[b, 8])
        wb = (w[b, 0], w[b, 1], w[b, 2])
        red = (ired[b, 0], ired[b, 1], fred[b, 0], ired[b, 2], fred[b, 1])
        for i in range(i0, i0 + n_steps):
            Rb, wb, aux = rkmk4_step(t0 + i * h, Rb, wb, h, args)
            red = reduce_flow(red, i, aux, tol)
        for j in range(9):
            R[b, j] = Rb[j]
        for j in range(3):
            w[b, j] = wb[j]
        ired[b, 0] = red[0]
        ired[b, 1] = red[1]
        ired[b, 2] = red[3]
        fred[b, 0] = red[2]
        fred[b, 1] = red[4]


def batch_final(R, w, t0, i_end, h, tol, args, ired, fred):
    """The reductions' last term at step ``i_end`` (the horizon) and the final distance."""
    for b in prange(R.shape[0]):
        Rb = (R[b, 0], R[b, 1], R[b, 2], R[b, 3], R[b, 4], R[b, 5], R[b, 6], R[b, 7], R[b, 8])
        wb = (w[b, 0], w[b, 1], w[b, 2])
        aux = field(t0 + i_end * h, Rb, wb, args)[1]
        red = reduce_flow((ired[b, 0], ired[b, 1], fred[b, 0], ired[b, 2], fred[b, 1]), i_end, aux, tol)
        ired[b, 0] = red[0]
        ired[b, 1] = red[1]
        ired[b, 2] = red[3]
        fred[b, 0] = red[2]
        fred[b, 1] = red[4]
        fred[b, 2] = aux[0]
