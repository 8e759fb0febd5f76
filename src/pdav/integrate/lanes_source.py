"""pdav's batched loop in SIMD lanes: many trajectories advanced side by side, one step at a time.

:mod:`pdav.integrate.batch_source` runs one trajectory after another, each a long chain of
dependent operations (a step is 1295 flops, most of them waiting on the one before). Here
the loop is turned inside out: for each step, the same operations run over a block of
trajectories laid out as structure-of-arrays (row ``j`` of ``X`` is component ``j`` of
every trajectory), so LLVM's loop vectorizer packs 4 trajectories in each AVX2 register (8
with AVX-512) and the chains of neighbouring lanes hide each other's latency.

The lane body is branch-free: it is built over the lanes' model
(:func:`pdav.integrate.compiled.lane_primitives`), where Rodrigues' coefficients always
come from their polynomial (no call to ``sin``, which does not vectorize) and ``select``,
``fmin`` and ``fmax`` are inlined selects; the reductions' ``if`` statements become selects.
The polynomial holds for squared angles below ``POLY_T2`` (pi/4 rad per step, far beyond
what a resolved integration step turns): the step reports its largest squared angle
``t2``, a lane beyond it keeps its state, and after the block's step the exact step
(:mod:`pdav.integrate.batch_source`'s, which branches to ``sin``) redoes it alone, so every
result is the one-trajectory loop's to rounding.

Placeholders rebound per build (:mod:`pdav.integrate.compiled`, the mechanism of
:mod:`pdav.model.backends`):

- ``step(t, R, w, h, args) -> (R1, w1, aux, residual, t2)`` over the lanes' model
  (:func:`pdav.integrate.kernel_source.rkmk4_lane_step`) and ``exact_step(t, R, w, h,
  args) -> (R1, w1, aux, residual)`` over the model itself;
- ``aux_of(t, R, w, args)``; ``lane_load(X, i)``, ``reduce(red, i, w, aux, res, par)``,
  ``lane_save(X, i, red)``: a reduction of :mod:`pdav.integrate.kernel_source` kept at
  ``X[i]``, ``X[i + BLOCK]``, ... (its step indices as float64, exact below 2^53);
  ``store(S, b, k, R, w, aux)``: a sample store.

:data:`BLOCK` trajectories make a block (64: their rows, 9 kB, stay in the L1 cache across
the steps; the reductions read their rows :data:`BLOCK` apart, ``kernel_source.LANE_STRIDE``).

Layout of ``X`` (flat, float64; :func:`lanes_chunk`): blocks of rows of :data:`BLOCK`
lanes; rows 0-8 ``R`` (row-major), 9-11 ``omega``, 12 a per-lane flag, from :data:`RED`
the reduction.
"""

from __future__ import annotations

from pdav.so3_scalar import POLY_T2

__all__ = ["lane_state", "lanes_chunk", "lanes_final"]

#: Rows of the lanes' array: the flag, then the reduction's first.
FLAG = 12
RED = 13
BLOCK = 64
N_AUX = 1


def step(t, R, w, h, args):  # rebound per build: the lanes' step (polynomial Rodrigues)
    raise NotImplementedError


def exact_step(t, R, w, h, args):  # rebound per build: the one-trajectory loop's step
    raise NotImplementedError


def aux_of(t, R, w, args):  # rebound per build
    raise NotImplementedError


def lane_load(X, r, b):  # rebound per build
    raise NotImplementedError


def reduce(red, i, w, aux, res, par):  # rebound per build
    raise NotImplementedError


def lane_save(X, r, b, red):  # rebound per build
    raise NotImplementedError


def store(S, b, k, R, w, aux):  # rebound per build
    raise NotImplementedError


def lane_state(X, b):
    """``(R, omega)`` of the lane at index ``b`` of its block (rows :data:`BLOCK` apart)."""
    R = (X[b], X[b + BLOCK], X[b + 2 * BLOCK], X[b + 3 * BLOCK], X[b + 4 * BLOCK],
         X[b + 5 * BLOCK], X[b + 6 * BLOCK], X[b + 7 * BLOCK], X[b + 8 * BLOCK])  # fmt: skip
    return R, (X[b + 9 * BLOCK], X[b + 10 * BLOCK], X[b + 11 * BLOCK])


def lanes_chunk(X, n_traj, t0, i0, n_steps, h, args, par, S, save_every):
    """Advance the first ``n_traj`` trajectories of ``X`` (and the padding of its last block)
    by ``n_steps`` steps of ``h`` from step index ``i0``, in place, with their reduction,
    storing the samples that fall on states ``i0 .. i0 + n_steps - 1`` into ``S``. Returns
    how many lane-steps the exact step redid.

    ``X`` is flat: block ``k`` holds rows of :data:`BLOCK` lanes from ``k * ROWS * BLOCK``
    (``ROWS = RED + reduction size``), trajectory ``k * BLOCK + j`` in lane ``j``. Every
    index of the lanes' loop is then a constant offset from the block's start, which lets
    LLVM prove that its stores and loads do not overlap (with the rows' stride a run-time
    value it asked for more run-time checks than it makes, and did not vectorize)."""
    rows = X.shape[0] // ((n_traj + BLOCK - 1) // BLOCK * BLOCK)
    redone = 0
    for o in range(0, X.shape[0], rows * BLOCK):
        # the block as its own array: lane indices from 0, which Numba's negative-index
        # wraparound test then drops (an index o + j of unknown sign stopped the vectorizer)
        Y = X[o : o + rows * BLOCK]
        first = o // rows  # the block's first trajectory
        for i in range(i0, i0 + n_steps):
            t = t0 + i * h
            if save_every > 0 and i % save_every == 0:  # rare: outside the vectorized loop
                for j in range(min(BLOCK, n_traj - first)):
                    R, w = lane_state(Y, j)
                    store(S, first + j, i // save_every, R, w, aux_of(t, R, w, args))
            big = 0
            for j in range(BLOCK):  # the lanes: LLVM vectorizes this loop
                R, w = lane_state(Y, j)
                R1, w1, aux, res, t2 = step(t, R, w, h, args)
                lane_save(Y, j + RED * BLOCK, reduce(lane_load(Y, j + RED * BLOCK), i, w, aux, res, par))
                out = t2 >= POLY_T2  # NaN: not out, and NaN on both paths alike
                Y[j] = R[0] if out else R1[0]
                Y[j + BLOCK] = R[1] if out else R1[1]
                Y[j + 2 * BLOCK] = R[2] if out else R1[2]
                Y[j + 3 * BLOCK] = R[3] if out else R1[3]
                Y[j + 4 * BLOCK] = R[4] if out else R1[4]
                Y[j + 5 * BLOCK] = R[5] if out else R1[5]
                Y[j + 6 * BLOCK] = R[6] if out else R1[6]
                Y[j + 7 * BLOCK] = R[7] if out else R1[7]
                Y[j + 8 * BLOCK] = R[8] if out else R1[8]
                Y[j + 9 * BLOCK] = w[0] if out else w1[0]
                Y[j + 10 * BLOCK] = w[1] if out else w1[1]
                Y[j + 11 * BLOCK] = w[2] if out else w1[2]
                Y[j + FLAG * BLOCK] = 1.0 if out else 0.0
                big += 1 if out else 0  # an integer sum: a reduction LLVM may reorder
            if big > 0:  # rare: a lane turned beyond the polynomial's interval
                for j in range(BLOCK):
                    if Y[j + FLAG * BLOCK] > 0.0:
                        R, w = lane_state(Y, j)
                        R1, w1, _, _ = exact_step(t, R, w, h, args)
                        for k in range(9):
                            Y[j + k * BLOCK] = R1[k]
                        for k in range(3):
                            Y[j + (9 + k) * BLOCK] = w1[k]
                        redone += 1
    return redone


def lanes_final(X, n_traj, t0, i_end, h, args, par, S, save_every, aux_end):
    """The reduction's last term at step ``i_end`` (the horizon), its sample, and its ``aux``
    into ``aux_end`` (n_traj, N_AUX)."""
    rows = X.shape[0] // ((n_traj + BLOCK - 1) // BLOCK * BLOCK)
    for n in range(n_traj):
        b = n // BLOCK * rows * BLOCK + n % BLOCK  # not negative: no wraparound to fear here
        R, w = lane_state(X, b)
        aux = aux_of(t0 + i_end * h, R, w, args)
        lane_save(X, b + RED * BLOCK, reduce(lane_load(X, b + RED * BLOCK), i_end, w, aux, 0.0, par))
        if save_every > 0 and i_end % save_every == 0:
            store(S, n, i_end // save_every, R, w, aux)
        for k in range(N_AUX):
            aux_end[n, k] = aux[k]
