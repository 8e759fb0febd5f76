"""The per-trajectory pieces of pdav's loops, in the scalar-and-tuple form of the model source.

:mod:`pdav.integrate.compiled` builds these with Numba, once per vector field: the names
``field``, ``diag_zero``, ``diag_max`` and ``N_DIAG`` below are placeholders that
each build rebinds (the same mechanism as :mod:`pdav.model.backends`). ``field(t, R, w,
args)`` returns ``(omega_dot, aux)`` (an LGVI build binds its torque field, ``(M, aux)``,
for :func:`aux_of`).

- :func:`rkmk4_step`: the method of :func:`pdav.integrate.lie_rk.rkmk4_step` (JAX), written
  for registers: the stages use ``R exp(S(u_i))``, the update ``R + R (exp(S(u)) - I)``; a
  test pins the two to rounding. :func:`rkmk4_flow_step` is the same step in the interface
  of the batched loop (:mod:`pdav.integrate.batch_source`): ``(R1, w1, aux, residual)``.
- :func:`run_chunk`: the single-trajectory loop with per-step maxima of ``|aux|``.
- The reductions the batched loop is built with (each an ``*_load`` / ``*_reduce`` /
  ``*_save`` triple over a tuple in registers; their initial rows are set by the caller):
  ``flow_*`` for basin maps and sweeps (:func:`flow_reduce`: convergence to the target,
  closest approach to the saddle, max ``Psi``), ``saddle_*`` for the manifold flows
  (:func:`saddle_reduce`: closest approach to the saddle with entry and exit of a ball,
  max ``|omega|``, max integrator residual), and the sample stores ``store_none`` /
  ``store_state``.
"""

from __future__ import annotations

from math import isfinite, sqrt

import numpy as np

from pdav.model.equations import axpy, dexpinv, dot, expm, fmax, mm, scale, times_expm

__all__ = [
    "rkmk4_stage",
    "rkmk4_combine",
    "rkmk4_increment",
    "rkmk4_rolled_increment",
    "rkmk4_step",
    "rkmk4_flow_step",
    "rkmk4_lane_step",
    "aux_of",
    "run_chunk",
    "flow_load",
    "flow_reduce",
    "flow_save",
    "flow_lane_load",
    "flow_lane_save",
    "saddle_load",
    "saddle_reduce",
    "saddle_save",
    "saddle_lane_load",
    "saddle_lane_save",
    "store_none",
    "store_state",
]

N_DIAG = 1
#: Lanes per block of :mod:`pdav.integrate.lanes_source` (rebound per build: a constant, so
#: that the lanes' rows are a known distance apart).
LANE_STRIDE = 1


def field(t, R, w, args):  # rebound per build
    raise NotImplementedError


def diag_zero():  # rebound per build: the N_DIAG running maxima at a sample's start
    raise NotImplementedError


def diag_max(acc, aux):  # rebound per build: running maxima of |diagnostics| (in registers)
    raise NotImplementedError


def rkmk4_stage(t, R, w, c, ku, kw, args):
    """One of RKMK4's stages 2-4 at ``t + c`` from the previous stage's ``(ku, kw)``: its
    rotation vector ``u = c ku`` and its ``(dexp^-1_u(w_s), field)``, ``w_s = w + c kw``."""
    u = scale(c, ku)
    ws = axpy(c, kw, w)
    return u, dexpinv(u, ws), field(t + c, mm(R, expm(u)), ws, args)[0]


def rkmk4_combine(h, w, k1u, k1w, k2u, k2w, k3u, k3w, k4u, k4w):
    """RKMK4's update from its four stages: ``(du, w1)``."""
    s6 = h / 6.0
    du = scale(s6, axpy(2.0, k2u, axpy(2.0, k3u, axpy(1.0, k1u, k4u))))
    w1 = axpy(s6, axpy(2.0, k2w, axpy(2.0, k3w, axpy(1.0, k1w, k4w))), w)
    return du, w1


def rkmk4_increment(t, R, w, h, args):
    """The stages of one RKMK4 step of ``R_dot = R S(w)``, ``w_dot = field``, written out
    one after another: ``(du, w1, aux at the start, (u2, u3, u4))``, ``R1 = R exp(S(du))``;
    ``u2 .. u4`` are the stages' rotation vectors, which the lanes' step checks
    (:func:`rkmk4_lane_step`). The lanes need the stages written out: a loop over them
    inside the loop over lanes stops LLVM's vectorizer (``benchmarks/bench_lanes.py``
    counts the packed instructions)."""
    k1w, aux = field(t, R, w, args)
    u2, k2u, k2w = rkmk4_stage(t, R, w, 0.5 * h, w, k1w, args)
    u3, k3u, k3w = rkmk4_stage(t, R, w, 0.5 * h, k2u, k2w, args)
    u4, k4u, k4w = rkmk4_stage(t, R, w, h, k3u, k3w, args)
    du, w1 = rkmk4_combine(h, w, w, k1w, k2u, k2w, k3u, k3w, k4u, k4w)
    return du, w1, aux, (u2, u3, u4)


def rkmk4_rolled_increment(t, R, w, h, args):
    """:func:`rkmk4_increment`'s ``(du, w1, aux)`` with stages 2-4 in one loop: the same
    arithmetic on the same values, so the same bits (``tests/test_lanes.py`` and
    ``tests/test_sampled_lanes.py`` pin the lanes, written out, to the loops built on
    this). The vector field, inlined, appears twice in the step instead of four times:
    cold, the batched loop compiles in 3.1-3.4 s instead of 4.7-5.0 s and the paper's
    tracking kernel in 5.1-5.6 s instead of 6.5-6.8 s (Zen 5), and both run as fast (as
    JAX's RKMK4, :func:`pdav.integrate.lie_rk.rkmk4_step`, runs its stages in one ``lax.scan``)."""
    k1w, aux = field(t, R, w, args)
    ku, kw = w, k1w
    k2u, k2w, k3u, k3w = w, k1w, w, k1w
    for s in range(3):
        _, ku, kw = rkmk4_stage(t, R, w, h if s == 2 else 0.5 * h, ku, kw, args)
        if s == 0:
            k2u, k2w = ku, kw
        elif s == 1:
            k3u, k3w = ku, kw
    du, w1 = rkmk4_combine(h, w, w, k1w, k2u, k2w, k3u, k3w, ku, kw)
    return du, w1, aux


def rkmk4_step(t, R, w, h, args):
    """One RKMK4 step of ``R_dot = R S(w)``, ``w_dot = field``: ``(R1, w1, aux at the start)``."""
    du, w1, aux = rkmk4_rolled_increment(t, R, w, h, args)
    return times_expm(R, du), w1, aux


def rkmk4_flow_step(t, R, w, h, args):
    """:func:`rkmk4_step` for the batched loop: ``(R1, w1, aux, residual)``, no residual (0)."""
    R1, w1, aux = rkmk4_step(t, R, w, h, args)
    return R1, w1, aux, 0.0


def rkmk4_lane_step(t, R, w, h, args):
    """:func:`rkmk4_flow_step` for the lanes (:mod:`pdav.integrate.lanes_source`), with the
    step's largest squared Rodrigues angle: ``(R1, w1, aux, residual, t2)``. Built over the
    lanes' model, whose Rodrigues coefficients always come from the polynomial; the loop
    redoes a step with ``t2`` beyond the polynomial's interval by the exact step. ``t2``
    costs 3 comparisons: its squares are Rodrigues' own (the compiler forms them once)."""
    du, w1, aux, (u2, u3, u4) = rkmk4_increment(t, R, w, h, args)
    t2 = fmax(fmax(dot(u2, u2), dot(u3, u3)), fmax(dot(u4, u4), dot(du, du)))
    return times_expm(R, du), w1, aux, 0.0, t2


def aux_of(t, R, w, args):
    """The field's ``aux`` at one state (the reductions' term at the horizon)."""
    return field(t, R, w, args)[1]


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


def flow_load(ired, fred, b):
    """Row ``b`` of the flow reductions: ints ``(first, last_out, i_min)``, floats ``(d_min, Psi_max)``."""
    return ired[b, 0], ired[b, 1], fred[b, 0], ired[b, 2], fred[b, 1]


def flow_reduce(red, i, w, aux, res, tol):
    """On-the-fly reductions of a flow: first step inside ``tol`` of the target, last step
    outside it, closest approach to the saddle and its step, max ``Psi`` (``w`` and ``res``,
    the batched loop's other inputs, unused)."""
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


def flow_save(ired, fred, b, red):
    ired[b, 0] = red[0]
    ired[b, 1] = red[1]
    ired[b, 2] = red[3]
    fred[b, 0] = red[2]
    fred[b, 1] = red[4]


def flow_lane_load(X, i):
    """:func:`flow_load` from the lanes' array: ``X[i + k LANE_STRIDE]``, ``k = 0 .. 4`` (the
    step indices held as float64, exact below 2^53; :mod:`pdav.integrate.lanes_source`)."""
    d = LANE_STRIDE
    return X[i], X[i + d], X[i + 2 * d], X[i + 3 * d], X[i + 4 * d]


def flow_lane_save(X, i, red):
    d = LANE_STRIDE
    X[i], X[i + d], X[i + 2 * d], X[i + 3 * d], X[i + 4 * d] = red


def saddle_reduce(red, i, w, aux, res, thr):
    """The approach to the antipodal saddle at state ``i``: closest eq:dmet distance
    ``aux[1]`` and its step, the step the flow entered the ball ``d <= thr`` that holds the
    closest approach (the step after its last exit before it), the first step after the
    closest approach outside it again (``-1``: not yet), the last step outside; and the
    running maxima of ``|omega|`` (rad/s) and of the integrator's residual ``res``."""
    dmin, imin, ienter, ileave, iabove, wmax, rmax = red
    d = aux[1]
    above = d > thr
    if d < dmin:
        dmin = d
        imin = i
        ienter = iabove + 1  # inside since the step after the last exit
        ileave = -1
    elif ileave < 0 and above:
        ileave = i
    if above:
        iabove = i
    wn = sqrt(dot(w, w))
    if wn > wmax:
        wmax = wn
    if res > rmax or res != res:  # a NaN residual is kept: the check refuses the flow
        rmax = res
    return dmin, imin, ienter, ileave, iabove, wmax, rmax


def saddle_load(ired, fred, b):
    """Row ``b``: ints ``(i_min, i_enter, i_leave, i_above)``, floats ``(d_min, |w|_max, res_max)``."""
    return fred[b, 0], ired[b, 0], ired[b, 1], ired[b, 2], ired[b, 3], fred[b, 1], fred[b, 2]


def saddle_save(ired, fred, b, red):
    fred[b, 0] = red[0]
    ired[b, 0] = red[1]
    ired[b, 1] = red[2]
    ired[b, 2] = red[3]
    ired[b, 3] = red[4]
    fred[b, 1] = red[5]
    fred[b, 2] = red[6]


def saddle_lane_load(X, i):
    """:func:`saddle_load` from the lanes' array: ``X[i + k LANE_STRIDE]``, ``k = 0 .. 6``."""
    d = LANE_STRIDE
    return X[i], X[i + d], X[i + 2 * d], X[i + 3 * d], X[i + 4 * d], X[i + 5 * d], X[i + 6 * d]


def saddle_lane_save(X, i, red):
    d = LANE_STRIDE
    X[i], X[i + d], X[i + 2 * d], X[i + 3 * d], X[i + 4 * d], X[i + 5 * d], X[i + 6 * d] = red


def store_none(S, b, k, R, w, aux):
    """No samples (the batched loop is built without storage)."""
    return


def store_state(S, b, k, R, w, aux):
    """Sample ``k`` of row ``b``: ``S[b, k] = (R (9, row-major), w (3), aux)``."""
    for j in range(9):
        S[b, k, j] = R[j]
    for j in range(3):
        S[b, k, 9 + j] = w[j]
    for j in range(len(aux)):
        S[b, k, 12 + j] = aux[j]
