"""Numba kernels built from the one model source: the fast single and batched CPU paths.

Why Numba beside JAX: a single trajectory is a long chain of tiny dependent operations.
XLA on the CPU dispatches each fused kernel separately, about 8 us per RKMK4 step of this
loop (some 280 kernels a step); the same arithmetic compiled into one loop costs well under
1 us, and a batched loop keeps each trajectory's state in registers. JAX stays the engine
for autodiff, vmap over states and GPUs.

Nothing here is an equation: the closed loop comes from :mod:`pdav.model.equations`
(compiled by :func:`pdav.model.backends.numba_backend`), the RKMK4 loops from
:mod:`pdav.integrate.kernel_source`, built once per vector field below. Parameters travel
as the flat arrays of :func:`pdav.model.arrays.pack_loop` (layout: :mod:`pdav.model.layout`).
"""

from __future__ import annotations

import functools
import math
import sys
import types

import numba as nb
import numpy as np

from pdav import so3_scalar
from pdav._rebind import build_backend, source_digest
from pdav.integrate import kernel_source
from pdav.model import equations
from pdav.model.arrays import pack_loop
from pdav.model.backends import NUMBA_OPTIONS, numba_backend

__all__ = ["pack", "run_chunk", "tracking_kernels", "flow_kernels", "batch_run", "diagnostics"]

_NB = numba_backend()
_jit = nb.njit(**NUMBA_OPTIONS)
_jit_inline = nb.njit(**NUMBA_OPTIONS, inline="always")  # see pdav.model.backends.NUMBA_INLINE
_closed_loop = _NB.closed_loop
_closed_loop_at = _NB.closed_loop_at
_reference = _NB.reference
_dot = _NB.dot


@_jit_inline
def _tracking_field(t, R, w, args):
    """eq:cld through eq:u and eq:eom; aux: ``(Psi, e_omega3, u1, u2, u3, |u|)``."""
    plant, model, gains, ref, r_start = args
    wdot, psi, ew3, u = _closed_loop(t, R, w, plant, model, gains, ref, r_start)
    return wdot, (psi, ew3, u[0], u[1], u[2], math.sqrt(_dot(u, u)))


@_jit
def _zero6():
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@_jit
def _max6(a, x):
    return (
        max(a[0], abs(x[0])), max(a[1], abs(x[1])), max(a[2], abs(x[2])),
        max(a[3], abs(x[3])), max(a[4], abs(x[4])), max(a[5], abs(x[5])),
    )  # fmt: skip


def _build(field, n_diag: int, prefix: str) -> types.SimpleNamespace:
    prims = {n: getattr(_NB, n) for n in equations.__all__ if n in vars(kernel_source)}
    # threads run chunks side by side (the kernels release the GIL), so the rows of one call
    # stay on one core: no nested parallelism inside Dask workers or the local thread pool
    prims.update(field=field, diag_zero=_zero6, diag_max=_max6, N_DIAG=n_diag, prange=range)

    def compile_fn(f):  # the step and the reductions inlined into the loops (~20 % a step)
        return _jit_inline(f) if f.__name__ in ("rkmk4_step", "reduce_flow") else _jit(f)

    digest = source_digest(so3_scalar, equations, kernel_source, sys.modules[__name__])
    return build_backend(kernel_source, prims, compile_fn, prefix=f"{prefix}{digest}_")


@functools.cache
def tracking_kernels() -> types.SimpleNamespace:
    """Kernels of the tracking loop (:func:`run_chunk` with per-step torque maxima)."""
    return _build(_tracking_field, 6, "trk_")


_flow_distances = _NB.flow_distances


@_jit_inline
def _flow_field(t, R, w, args):
    """The closed loop with aux ``(d_desired, d_saddle, Psi)`` (eq:dmet, eq:psi)."""
    plant, model, gains, ref, r_start = args
    r_d, q_d, q_d_dot, om_d, om_d_dot = _reference(t, ref, r_start)
    wdot, psi, _, _ = _closed_loop_at(R, w, plant, model, gains, r_d, q_d, q_d_dot, om_d, om_d_dot)
    return wdot, _flow_distances(R, w, q_d, om_d, psi)


@_jit_inline
def _held_flow_field(t, R, w, args):
    """:func:`_flow_field` for a reference that does not move: its state is evaluated once,
    before the loop (``args = (plant, model, gains, (R_d, q_d, q_d_dot, omega_d, omega_d_dot))``)."""
    plant, model, gains, rs = args
    r_d, q_d, q_d_dot, om_d, om_d_dot = rs
    wdot, psi, _, _ = _closed_loop_at(R, w, plant, model, gains, r_d, q_d, q_d_dot, om_d, om_d_dot)
    return wdot, _flow_distances(R, w, q_d, om_d, psi)


@functools.cache
def flow_kernels() -> types.SimpleNamespace:
    """Kernels of flows reduced on the fly (basin maps, sweeps): aux ``(d_des, d_saddle, Psi)``."""
    return _build(_flow_field, 6, "flow_")


@functools.cache
def held_flow_kernels() -> types.SimpleNamespace:
    """:func:`flow_kernels` for a constant reference (convergence maps hold ``R_d``)."""
    return _build(_held_flow_field, 6, "hflow_")


def _is_held(ref: np.ndarray) -> bool:
    """True when the reference table describes a constant reference: the paper's kind (the
    consistent one turns ``R_d`` at the spin) with every segment angle zero."""
    from pdav.model import layout

    if ref[layout.REF_CONSISTENT] > 0.5:
        return False
    n = (len(ref) - layout.REF_SEG0) // layout.SEG_STRIDE
    angles = ref[layout.REF_SEG0 + layout.SEG_ANGLE :: layout.SEG_STRIDE][:n]
    return bool(np.all(angles == 0.0))


def run_chunk(t0, i0, R0, w0, h, n_samples, sps, plant, model, gains, ref, r_start):
    """RKMK4 of the tracking loop from ``(R0, w0)`` at step index ``i0`` (time ``t0 + i h``).

    Returns ``(R (n, 9), w (n, 3), amax (n, 6))`` at the ends of the ``n_samples`` sample
    intervals; ``amax`` holds the per-step maxima of ``Psi``, ``|e_omega3|``, ``|u_1..3|``
    and ``|u|`` over each interval.
    """
    return tracking_kernels().run_chunk(
        float(t0), int(i0), R0, w0, float(h), int(n_samples), int(sps), (plant, model, gains, ref, r_start)
    )


#: Steps of one trajectory per kernel call of :func:`batch_run` times rows: calls are
#: sliced to about this many steps (~0.1-0.3 s) so that an interrupt is seen between them.
SLICE_STEPS = 200_000


def batch_run(
    R0: np.ndarray, w0: np.ndarray, t0: float, h: float, tol: float, n_steps: int, packed, *, stop=None
):
    """Batched flows of the closed loop, reduced on the fly (one core; callers thread chunks).

    ``R0`` (B, 3, 3), ``w0`` (B, 3); ``packed`` from :func:`pack`. Returns ``(R, w, first,
    last_out, d_min, i_min, psi_max, d_final)`` with step indices as integers (``-1`` for
    never), as the JAX engine does. The kernel releases the GIL; the horizon is advanced in
    slices of about :data:`SLICE_STEPS` trajectory-steps, and ``stop()`` (if given) is asked
    between slices: when it returns true a :class:`KeyboardInterrupt` is raised.
    """
    plant, model, gains, ref, r_start = packed
    if _is_held(ref):  # the reference's state, once: the same numbers as evaluating it per step
        k = held_flow_kernels()
        args = (plant, model, gains, _reference(float(t0), ref, r_start))
    else:
        k = flow_kernels()
        args = tuple(packed)
    b = R0.shape[0]
    R = np.ascontiguousarray(np.asarray(R0, dtype=np.float64).reshape(b, 9)).copy()
    w = np.ascontiguousarray(np.asarray(w0, dtype=np.float64)).copy()
    ired = np.full((b, 3), -1, dtype=np.int64)
    fred = np.empty((b, 3))
    fred[:, 0], fred[:, 1], fred[:, 2] = np.inf, -np.inf, np.nan
    per_call = max(1, SLICE_STEPS // max(b, 1))
    i = 0
    while i < n_steps:
        n = min(per_call, n_steps - i)
        k.batch_chunk(R, w, float(t0), int(i), int(n), float(h), float(tol), args, ired, fred)
        i += n
        if stop is not None and stop():
            raise KeyboardInterrupt
    k.batch_final(R, w, float(t0), int(n_steps), float(h), float(tol), args, ired, fred)
    return R.reshape(b, 3, 3), w, ired[:, 0], ired[:, 1], fred[:, 0], ired[:, 2], fred[:, 1], fred[:, 2]


_control_torque = _NB.control_torque


@_jit
def _diagnostics_kernel(t, R, w, model, gains, ref, r_start, u_out, psi_out, ew_out, qd_out):
    for i in range(t.shape[0]):
        Ri = (R[i, 0], R[i, 1], R[i, 2], R[i, 3], R[i, 4], R[i, 5], R[i, 6], R[i, 7], R[i, 8])
        wi = (w[i, 0], w[i, 1], w[i, 2])
        r_d, q_d, q_d_dot, om_d, om_d_dot = _reference(t[i], ref, r_start)
        u, err = _control_torque(model, gains, Ri, wi, r_d, q_d, q_d_dot, om_d, om_d_dot)
        psi_out[i] = err[0]
        for j in range(3):
            u_out[i, j] = u[j]
            ew_out[i, j] = err[4][j]
            qd_out[i, j] = q_d[j]


def diagnostics(t: np.ndarray, R: np.ndarray, w: np.ndarray, packed) -> tuple[np.ndarray, ...]:
    """Control torque (N m), ``Psi``, ``e_omega`` (rad/s) and ``q_d`` at sampled states
    ``t`` (n,), ``R`` (n, 3, 3), ``w`` (n, 3): eq:u, eq:psi, eq:eo from the model source."""
    n = len(t)
    u, psi, ew, qd = np.empty((n, 3)), np.empty(n), np.empty((n, 3)), np.empty((n, 3))
    plant, model, gains, ref, r_start = packed
    _diagnostics_kernel(
        np.ascontiguousarray(t, dtype=np.float64),
        np.ascontiguousarray(np.asarray(R, dtype=np.float64).reshape(n, 9)),
        np.ascontiguousarray(w, dtype=np.float64),
        model, gains, ref, r_start, u, psi, ew, qd,
    )  # fmt: skip
    return u, psi, ew, qd


def pack(la) -> tuple[np.ndarray, ...]:
    """Flatten :class:`~pdav.model.closed_loop.LoopArrays` into the kernels' float64 arrays:
    ``(plant, model, gains, ref, r_start)`` (see :func:`pdav.model.arrays.pack_loop`)."""
    return pack_loop(la)
