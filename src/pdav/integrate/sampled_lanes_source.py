"""The sampled PDAV loop in SIMD lanes: many runs advanced side by side, one step at a time.

:mod:`pdav.integrate.sampled_source` runs one sampled loop after another, each a chain of
dependent RKMK4 steps. Here a block of :data:`BLOCK` runs (each its own plant, controller
model, gains, reference, hardware and noise) goes through each sample period together: the
work done once per sample (the reference, the measurement, eq:u, the delay line, the
actuator's state at the holds' ends) one lane after another with the one-run loop's own
functions (:func:`~pdav.integrate.sampled_source.sample_state`, ``sample_command``,
``actuator_period``), then the period's RKMK4 steps with every lane's state and parameters in rows of
:data:`BLOCK` lanes (structure of arrays), a loop LLVM vectorizes as it does
:mod:`pdav.integrate.lanes_source`'s. The semantics and the arithmetic are
:mod:`pdav.integrate.sampled_source`'s, step for step: the lanes' Rodrigues coefficients
come from the polynomial, which the exact step takes too within its interval (a lane's
step beyond it is redone by the exact step), and both builds take ``exp`` from
:mod:`pdav.model.vector_exp`, so a run gives the same numbers in a lane as alone, whatever
runs share its block (``tests/test_sampled_lanes.py``).

A lane's period is ``M`` steps: with a split delay, ``m1`` steps of ``h1 = f / m1`` under the
oldest command ``c0`` from the actuator state ``z`` at ``t_k``, then ``m2`` of ``h2 = (T - f) /
m2`` under ``c1`` from its state at ``t_k + f``; without, ``m2`` steps of ``T / m2`` under ``c0``.
``m1`` varies with the dispersed delay, so each lane selects its hold per step, and lanes
past their ``M`` (or stopped: not finite, or padding) keep their state. Whether the
actuator has a lag or a rate limit is the same for every lane of one call (``lag``,
``slew``; the caller groups runs by it), so its branches are the same for all lanes.

Placeholders rebound per build (:mod:`pdav.integrate.sampled_kernels`): ``step(s, R, w, h,
args) -> (R1, w1, aux, residual, t2)``, RKMK4 over the held-command plant on the lanes'
model (:func:`pdav.integrate.kernel_source.rkmk4_lane_step`), ``exact_step(s, R, w, h, args)
-> (R1, w1, aux)`` over the model itself, and ``lane_plant(W, j)``, the plant of lane ``j``
as a tuple of its rows (generated from the plant's layout).
"""

from __future__ import annotations

from math import isfinite

import numpy as np

from pdav.integrate.sampled_source import actuator_period, fill_nan, sample_command, sample_state
from pdav.so3_scalar import POLY_T2

__all__ = [
    "lane_state",
    "lane_args",
    "lane_time",
    "lane_hold_steps",
    "redo_flagged",
    "sampled_lanes_block",
    "sampled_lanes_rows",
]

#: Lanes per block: the block's 64 rows of BLOCK lanes (with today's plant: 16 kB) stay in
#: the L1 cache across a period's steps.
BLOCK = 32
# rows of a block's work array, BLOCK lanes each
C0, C1, Z0, ZF = 13, 16, 19, 22  # held commands and actuator states at the holds' starts
H1, H2, M1, STEPS = 25, 26, 27, 28  # the holds' steps, m1 and the period's step count M
ACT = 29  # (w_b, rate, limit_x, limit_y, limit_z)
PLANT = 34  # the plant's flat array, PLANT_SIZE rows
FLAG = 12


def step(s, R, w, h, args):  # rebound per build: the lanes' RKMK4 over the held command
    raise NotImplementedError


def exact_step(s, R, w, h, args):  # rebound per build: the one-run loop's RKMK4 step
    raise NotImplementedError


def lane_plant(W, j):  # rebound per build: the plant rows of lane j as a tuple
    raise NotImplementedError


def lane_state(W, j):
    R = (W[j], W[j + BLOCK], W[j + 2 * BLOCK], W[j + 3 * BLOCK], W[j + 4 * BLOCK],
         W[j + 5 * BLOCK], W[j + 6 * BLOCK], W[j + 7 * BLOCK], W[j + 8 * BLOCK])  # fmt: skip
    return R, (W[j + 9 * BLOCK], W[j + 10 * BLOCK], W[j + 11 * BLOCK])


def lane_args(W, j, first, lag, slew):
    """The held field's args of lane ``j`` in its first hold (``first``) or its second.
    Both holds' rows are loaded, then selected: a load under a condition stops LLVM's
    vectorizer (it cannot prove the row readable for the lanes that skip it)."""
    a0, a1, a2 = W[j + C0 * BLOCK], W[j + (C0 + 1) * BLOCK], W[j + (C0 + 2) * BLOCK]
    b0, b1, b2 = W[j + C1 * BLOCK], W[j + (C1 + 1) * BLOCK], W[j + (C1 + 2) * BLOCK]
    y0, y1, y2 = W[j + Z0 * BLOCK], W[j + (Z0 + 1) * BLOCK], W[j + (Z0 + 2) * BLOCK]
    x0, x1, x2 = W[j + ZF * BLOCK], W[j + (ZF + 1) * BLOCK], W[j + (ZF + 2) * BLOCK]
    c = (a0 if first else b0, a1 if first else b1, a2 if first else b2)
    z0 = (y0 if first else x0, y1 if first else x1, y2 if first else x2)
    act = (W[j + ACT * BLOCK], W[j + (ACT + 1) * BLOCK], W[j + (ACT + 2) * BLOCK],
           W[j + (ACT + 3) * BLOCK], W[j + (ACT + 4) * BLOCK])  # fmt: skip
    return (lane_plant(W, j), z0, c, act, lag, slew)


def lane_time(W, j, i):
    """``(first, s, h)``: whether step ``i`` of the period is in the first hold, the time
    into its hold and its step, as the one-run loop computes them (``i h`` per hold)."""
    m1, h1, h2 = W[j + M1 * BLOCK], W[j + H1 * BLOCK], W[j + H2 * BLOCK]
    first = i < m1
    h = h1 if first else h2
    s = (i if first else i - m1) * h  # i - m1: small integers, exact
    return first, s, h


def lane_hold_steps(W, lag, slew):
    """The period's RKMK4 steps of every lane of the block ``W`` (each lane its ``M``), in
    place; returns how many lane-steps the exact step redid."""
    n_steps = 0
    for j in range(BLOCK):
        n_steps = max(n_steps, int(W[j + STEPS * BLOCK]))
    redone = 0
    for i in range(n_steps):
        big = 0
        for j in range(BLOCK):  # the lanes: LLVM vectorizes this loop
            R, w = lane_state(W, j)
            first, s, h = lane_time(W, j, i)
            R1, w1, _, _, t2 = step(s, R, w, h, lane_args(W, j, first, lag, slew))
            active = i < W[j + STEPS * BLOCK]
            out = active & (t2 >= POLY_T2)  # NaN: not out
            keep = out | (not active)
            W[j] = R[0] if keep else R1[0]
            W[j + BLOCK] = R[1] if keep else R1[1]
            W[j + 2 * BLOCK] = R[2] if keep else R1[2]
            W[j + 3 * BLOCK] = R[3] if keep else R1[3]
            W[j + 4 * BLOCK] = R[4] if keep else R1[4]
            W[j + 5 * BLOCK] = R[5] if keep else R1[5]
            W[j + 6 * BLOCK] = R[6] if keep else R1[6]
            W[j + 7 * BLOCK] = R[7] if keep else R1[7]
            W[j + 8 * BLOCK] = R[8] if keep else R1[8]
            W[j + 9 * BLOCK] = w[0] if keep else w1[0]
            W[j + 10 * BLOCK] = w[1] if keep else w1[1]
            W[j + 11 * BLOCK] = w[2] if keep else w1[2]
            W[j + FLAG * BLOCK] = 1.0 if out else 0.0
            big += 1 if out else 0
        if big > 0:  # rare: a lane turned beyond the polynomial's interval
            redone += redo_flagged(W, i, lag, slew)
    return redone


def redo_flagged(W, i, lag, slew):
    """Step ``i`` of the flagged lanes by the exact step (a function of its own: inlined,
    it made the lanes' loop slower to compile, not faster to run). Returns how many."""
    redone = 0
    for j in range(BLOCK):
        if W[j + FLAG * BLOCK] > 0.0:
            R, w = lane_state(W, j)
            first, s, h = lane_time(W, j, i)
            R1, w1, _ = exact_step(s, R, w, h, lane_args(W, j, first, lag, slew))
            for k in range(9):
                W[j + k * BLOCK] = R1[k]
            for k in range(3):
                W[j + (9 + k) * BLOCK] = w1[k]
            redone += 1
    return redone


def sampled_lanes_block(
    b0, nb, R0, w0, plant, model, gains, ref, r_start, act, sens, lay, timing, noise,
    o_R, o_w, o_psi, o_ew, o_u, o_tau, o_tpk, o_wm, done, lag, slew,
):  # fmt: skip
    """Rows ``b0 .. b0 + nb - 1`` (``nb <= BLOCK``) as one block of lanes: the outputs and
    ``done`` of :func:`pdav.integrate.sampled_source.sampled_run` for each. Returns the
    lane-steps redone by the exact step."""
    n = noise.shape[1]
    n_plant = plant.shape[1]
    W = np.zeros((PLANT + n_plant) * BLOCK)
    nbuf_max = 0
    for j in range(nb):
        nbuf_max = max(nbuf_max, lay[b0 + j, 2])
    buf = np.zeros((BLOCK, nbuf_max + 1, 3))  # per lane: its commands in flight, oldest first
    Z = np.zeros((BLOCK, 3))  # per lane: the actuator's state at t_k
    for j in range(BLOCK):
        b = b0 + min(j, nb - 1)  # padding lanes copy the last run and never step
        for r in range(9):
            W[j + r * BLOCK] = R0[b, r]
        for r in range(3):
            W[j + (9 + r) * BLOCK] = w0[b, r]
        for r in range(5):
            W[j + (ACT + r) * BLOCK] = act[b, r]
        for r in range(n_plant):
            W[j + (PLANT + r) * BLOCK] = plant[b, r]
        if j < nb:  # the lane's steps: its layout, fixed for the run (padding keeps M = 0)
            T, f, split, m1, m2 = timing[b, 0], timing[b, 1], lay[b, 3] > 0, lay[b, 4], lay[b, 5]
            W[j + H1 * BLOCK] = f / m1 if split else 0.0
            W[j + H2 * BLOCK] = (T - f) / m2 if split else T / m2
            W[j + M1 * BLOCK] = float(m1) if split else 0.0
            W[j + STEPS * BLOCK] = float(m1 + m2 if split else m2)
    alive = np.zeros(BLOCK, dtype=np.bool_)
    alive[:nb] = True
    redone = 0
    for k in range(n + 1):
        for j in range(nb):
            if not alive[j]:
                continue
            b = b0 + j
            R, w = lane_state(W, j)
            if not (isfinite(w[0]) and isfinite(w[1]) and isfinite(w[2])):
                fill_nan(k, o_R[b], o_w[b], o_psi[b], o_ew[b], o_u[b], o_tau[b], o_tpk[b], o_wm[b])
                done[b] = k
                alive[j] = False
                W[j + STEPS * BLOCK] = 0.0
                continue
            T, f = timing[b, 0], timing[b, 1]
            nbuf, split = lay[b, 2], lay[b, 3] > 0
            rs = sample_state(k, R, w, ref[b], r_start[b], gains[b], T, o_R[b], o_w[b], o_psi[b], o_ew[b])
            if k == n:
                done[b] = n
                continue
            u, w_m = sample_command(R, w, noise[b, k], sens[b], model[b], gains[b], rs)
            for r in range(3):
                buf[j, nbuf, r] = u[r]
                o_u[b, k, r] = u[r]
                o_wm[b, k, r] = w_m[r]
            for r in range(3):
                c0 = buf[j, 0, r]
                c1 = buf[j, 1, r] if split else c0
                tau, z_f, peak, z_end = actuator_period(
                    Z[j, r], c0, c1, split, T, f, act[b, 0], act[b, 1], act[b, 2 + r], lag, slew
                )
                o_tau[b, k, r] = tau
                o_tpk[b, k, r] = peak
                W[j + (C0 + r) * BLOCK] = c0
                W[j + (C1 + r) * BLOCK] = c1
                W[j + (Z0 + r) * BLOCK] = Z[j, r]
                W[j + (ZF + r) * BLOCK] = z_f
                Z[j, r] = z_end
            for i in range(nbuf):
                for r in range(3):
                    buf[j, i, r] = buf[j, i + 1, r]
        if k < n:
            redone += lane_hold_steps(W, lag, slew)
    return redone


def sampled_lanes_rows(
    R0, w0, plant, model, gains, ref, r_start, act, sens, lay, timing, noise,
    o_R, o_w, o_psi, o_ew, o_u, o_tau, o_tpk, o_wm, done, lag, slew,
):  # fmt: skip
    """:func:`pdav.integrate.sampled_source.sampled_rows` in blocks of :data:`BLOCK` lanes
    (``lag``, ``slew``: the actuator of every row). Returns the lane-steps redone exactly."""
    redone = 0
    for b0 in range(0, R0.shape[0], BLOCK):
        redone += sampled_lanes_block(
            b0, min(BLOCK, R0.shape[0] - b0), R0, w0, plant, model, gains, ref, r_start, act, sens,
            lay, timing, noise, o_R, o_w, o_psi, o_ew, o_u, o_tau, o_tpk, o_wm, done, lag, slew,
        )  # fmt: skip
    return redone
