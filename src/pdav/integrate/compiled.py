"""Numba kernels built from the one model source: the fast single and batched CPU paths.

Why Numba beside JAX: a single trajectory is a long chain of tiny dependent operations.
XLA on the CPU dispatches each fused kernel separately, about 8 us per RKMK4 step of this
loop (some 280 kernels a step); the same arithmetic compiled into one loop costs well under
1 us, and a batched loop keeps each trajectory's state in registers. JAX stays the engine
for autodiff, vmap over states and GPUs.

Nothing here is an equation: the closed loop comes from :mod:`pdav.model.equations`
(compiled by :func:`pdav.model.backends.numba_backend`), the steps and reductions from
:mod:`pdav.integrate.kernel_source` (RKMK4) and :mod:`pdav.integrate.lgvi_source` (the
LGVI), built once per vector field below, and the batched loop from
:mod:`pdav.integrate.batch_source`, built once per (stepper, field, reduction, sample
store) by :func:`batch_kernels`:

- :func:`batch_run`: basin maps and sweeps (reduction ``flow``, nothing stored);
- :func:`flow_run` / :func:`threaded_flow_run`: any build, e.g. the manifold flows
  (reduction ``saddle``, samples every ``save_every`` steps), split over threads.

Each build compiles on first use and is cached on disk (Numba ``cache=True``; the
functions' names carry a digest of the sources). Parameters travel as the flat arrays of
:func:`pdav.model.arrays.pack_loop` (layout: :mod:`pdav.model.layout`).
"""

from __future__ import annotations

import functools
import math
import sys
from collections.abc import Callable
from typing import cast

import numba as nb
import numpy as np

from pdav._backend_types import BatchBackend, KernelBackend, LanesBackend, LgviBackend, ModelBackend
from pdav._rebind import build_backend, rebound, source_digest
from pdav.integrate import batch_source, kernel_source, lanes_source, lgvi_source
from pdav.model import backends, equations, layout
from pdav.model.arrays import pack_loop
from pdav.model.backends import NUMBA_INLINE, compiled_selects, numba_backend, numba_options, numba_primitives

__all__ = [
    "pack",
    "run_chunk",
    "tracking_kernels",
    "batch_kernels",
    "lane_primitives",
    "lane_model",
    "lane_step_build",
    "lane_kernels",
    "lane_array",
    "lgvi_kernels",
    "flow_run",
    "load_kernels",
    "threaded_flow_run",
    "batch_run",
    "diagnostics",
    "control_at",
    "control_into",
]

_NB = numba_backend()
_jit = nb.njit(**numba_options())
_jit_inline = nb.njit(**numba_options(inline="always"))  # see pdav.model.backends.NUMBA_INLINE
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


#: Source functions inlined into their callers at Numba's IR level (the step and the
#: reductions run once per step; see pdav.model.backends.NUMBA_INLINE for why).
_INLINE = frozenset(
    {
        "rkmk4_stage", "rkmk4_combine", "rkmk4_increment", "rkmk4_rolled_increment", "rkmk4_step",
        "rkmk4_flow_step", "rkmk4_lane_step",
        "flow_load", "flow_reduce", "flow_save", "flow_lane_load", "flow_lane_save",
        "saddle_load", "saddle_reduce", "saddle_save", "saddle_lane_load", "saddle_lane_save",
        "solve3", "unit", "rotation_map", "rotation_jacobian_column", "rotation_jacobian",
        "solve_rotation", "torque_jacobian_column", "torque_jacobian", "lgvi_flow_step",
        "times_expm",
    }
)  # fmt: skip


def _compile(f):
    return _jit_inline(f) if f.__name__ in _INLINE else _jit(f)


@functools.cache  # read once per process: every build's names carry it
def _digest() -> str:
    # every text that reaches the compiled code: Numba's cache checks only the caller's file
    return source_digest(
        *backends.model_modules(), kernel_source, lgvi_source, batch_source, lanes_source,
        sys.modules[__name__],
    )  # fmt: skip


def _build(field, n_diag: int, prefix: str) -> KernelBackend:
    """:mod:`pdav.integrate.kernel_source` over one vector field (steps, reductions, run_chunk)."""
    prims = {n: getattr(_NB, n) for n in equations.__all__ if n in vars(kernel_source)}
    prims.update(field=field, diag_zero=_zero6, diag_max=_max6, N_DIAG=n_diag)
    return cast(KernelBackend, build_backend(kernel_source, prims, _compile, prefix=f"{prefix}{_digest()}_"))


def _lgvi_build(torque, prefix: str) -> LgviBackend:
    """:mod:`pdav.integrate.lgvi_source` over one torque field."""
    prims = {n: getattr(_NB, n) for n in equations.__all__ if n in vars(lgvi_source)}
    prims.update(torque=torque, inertia=_inertia)
    return cast(LgviBackend, build_backend(lgvi_source, prims, _compile, prefix=f"{prefix}{_digest()}_"))


@functools.cache
def tracking_kernels() -> KernelBackend:
    """Kernels of the tracking loop (:func:`run_chunk` with per-step torque maxima)."""
    return _build(_tracking_field, 6, "trk_")


_flow_distances = _NB.flow_distances
_control_torque = _NB.control_torque
_external_torque = _NB.external_torque
_add = _NB.add
_mat9 = _NB.mat9


@_jit_inline
def _flow_at(R, w, plant, model, gains, rs):
    """The closed loop at the reference state ``rs`` with aux ``(d_desired, d_saddle, Psi)``
    (eq:dmet, eq:psi)."""
    r_d, q_d, q_d_dot, om_d, om_d_dot = rs
    wdot, psi, _, _ = _closed_loop_at(R, w, plant, model, gains, r_d, q_d, q_d_dot, om_d, om_d_dot)
    return wdot, _flow_distances(R, w, q_d, om_d, psi)


@_jit_inline
def _flow_field(t, R, w, args):
    """:func:`_flow_at` at the reference of time ``t``."""
    plant, model, gains, ref, r_start = args
    return _flow_at(R, w, plant, model, gains, _reference(t, ref, r_start))


@_jit_inline
def _held_flow_field(t, R, w, args):
    """:func:`_flow_at` for a reference that does not move: its state is evaluated once,
    before the loop (``args = (plant, model, gains, (R_d, q_d, q_d_dot, omega_d, omega_d_dot))``)."""
    plant, model, gains, rs = args
    return _flow_at(R, w, plant, model, gains, rs)


@_jit_inline
def _torque_at(R, w, plant, model, gains, rs):
    """The LGVI's applied torque ``u`` plus the plant's external torque (eq:u_1, eq:eom_1;
    :func:`pdav.integrate.lgvi.closed_loop_torque`) with the aux of :func:`_flow_at`."""
    r_d, q_d, q_d_dot, om_d, om_d_dot = rs
    u, err = _control_torque(model, gains, R, w, r_d, q_d, q_d_dot, om_d, om_d_dot)
    return _add(u, _external_torque(plant, R, w)), _flow_distances(R, w, q_d, om_d, err[0])


@_jit
def _flow_torque(t, R, w, args):
    """:func:`_torque_at` at the reference of time ``t``."""
    plant, model, gains, ref, r_start = args
    return _torque_at(R, w, plant, model, gains, _reference(t, ref, r_start))


@_jit
def _held_flow_torque(t, R, w, args):
    """:func:`_torque_at` for a reference evaluated once (the args of :func:`_held_flow_field`)."""
    plant, model, gains, rs = args
    return _torque_at(R, w, plant, model, gains, rs)


@_jit_inline
def _inertia(args):
    """The true plant's inertia ``J`` (kg m^2) from the packed plant (the LGVI's ``J``)."""
    return _mat9(args[0], layout.P_J)


#: Fastmath flags of the batched RKMK4 builds for a reference held at ``R_d = I`` (the basin
#: maps' setting), per reduction; applied to the model's arithmetic and the step, not to the
#: reductions. ``nnan`` and ``nsz`` let LLVM drop the products with the reference's zeros
#: (``0 x`` is ``0`` only for a finite ``x`` and when the sign of a zero does not matter):
#: every finite result stays the same bit for bit (1.17x faster a step). ``contract`` lets
#: it fuse products and sums (FMA, 1.13x more): the states then differ from the other builds
#: by rounding, so only the ``flow`` reduction (basin maps, sweeps: tests/test_batch.py
#: bounds the difference) has it; the manifold's ``saddle`` flows, which amplify rounding at
#: the saddle's unstable exponent, stay equal to the single-trajectory kernel bit for bit.
IDENTITY_FASTMATH = {
    "flow": frozenset({"nnan", "nsz", "contract"}),
    "saddle": frozenset({"nnan", "nsz"}),
}
#: Functions of the identity builds compiled without fastmath: the reductions and sample
#: stores (their comparisons see the NaN of a diverged flow as the other builds do).
_STRICT = frozenset(
    {
        "flow_load", "flow_reduce", "flow_save", "saddle_load", "saddle_reduce",
        "saddle_save", "store_none", "store_state", "run_chunk",
    }
)  # fmt: skip


def _identity_flow_field(t, R, w, args):
    """:func:`_held_flow_field` for the reference held at ``R_d = I``, ``omega_d = spin e3``
    (eq:des): its state is written as constants (``args = (plant, model, gains, spin)``),
    so the compiler drops what multiplies its zeros (see :data:`IDENTITY_FASTMATH`).
    ``closed_loop_at`` and ``flow_distances`` are bound per build (:func:`_identity_build`)."""
    plant, model, gains, spin = args
    r_d = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    q_d = (0.0, 0.0, 1.0)
    zero = (0.0, 0.0, 0.0)
    om_d = (0.0, 0.0, spin)
    wdot, psi, _, _ = closed_loop_at(R, w, plant, model, gains, r_d, q_d, zero, om_d, zero)  # noqa: F821
    return wdot, flow_distances(R, w, q_d, om_d, psi)  # noqa: F821


def _identity_same_flow_field(t, R, w, args):
    """:func:`_identity_flow_field` when the controller's model is the plant (the paper's
    setting; ``args = (plant, gains, spin)``): one array for both, so the compiler forms
    their common terms (``f`` of eq:u, eq:eom_1) once. ``identity_field`` is bound per build."""
    plant, gains, spin = args
    return identity_field(t, R, w, (plant, plant, gains, spin))  # noqa: F821


@functools.cache
def lane_primitives() -> dict:
    """The primitives of the lanes' model (:mod:`pdav.integrate.lanes_source`): ``select``,
    ``fmin`` and ``fmax`` inlined (a call stops LLVM's loop vectorizer), and ``branch``
    taking its first side, the common case the source puts there (Rodrigues' polynomial, the
    only ``branch`` of the source): the lanes' loop checks the step's largest squared angle
    and redoes the steps beyond the polynomial's interval by the exact step (``exp`` is
    every Numba build's, :mod:`pdav.model.vector_exp`)."""
    jit_inline = nb.njit(**numba_options(inline="always"))

    @jit_inline
    def branch(c, f, g, x):
        return f(x)

    return {**numba_primitives(), **compiled_selects(jit_inline), "branch": branch}


def _compilers(flags: frozenset) -> Callable[[Callable], Callable]:
    """How a build compiles each source function: with fastmath ``flags`` (the reductions
    and stores, :data:`_STRICT`, without). The lanes need no more inlining than the other
    builds: LLVM inlines the small functions itself before it vectorizes (a call left in
    the loop would stop it), and inlining everything at Numba's level took 4x as long to
    compile for the same code."""
    opts = numba_options(fastmath=set(flags)) if flags else numba_options()
    jit, jit_inline = nb.njit(**opts), nb.njit(**opts, inline="always")

    def compile_fn(f):
        if f.__name__ in _STRICT:
            return _compile(f)
        return jit_inline(f) if f.__name__ in _INLINE | NUMBA_INLINE else jit(f)

    return compile_fn


@functools.cache
def _model_build(flags: frozenset, lanes: bool) -> ModelBackend:
    """The model source compiled with fastmath ``flags``, for the lanes or not."""
    if not flags and not lanes:
        return _NB
    prims = lane_primitives() if lanes else numba_primitives()
    tag = "".join(sorted(x[:2] for x in flags)) + ("L" if lanes else "")
    return cast(
        ModelBackend, build_backend(equations, prims, _compilers(flags), prefix=f"nbf{tag}_{_digest()}_")
    )


def lane_model() -> ModelBackend:
    """The model source over the lanes' primitives (:func:`lane_primitives`), no fastmath."""
    return _model_build(frozenset(), True)


def lane_step_build(field, prefix: str) -> KernelBackend:
    """:mod:`pdav.integrate.kernel_source` over a vector ``field`` of the lanes' model
    (:func:`lane_model`), compiled as the lanes' builds are; its ``rkmk4_lane_step`` is the
    step of a lanes' loop."""
    return _kernel_build(lane_model(), field, _compilers(frozenset()), f"{prefix}{_digest()}_")


def _lane_field(held: bool, model: ModelBackend, prefix: str):
    """:func:`_flow_field` (or :func:`_held_flow_field`) over the lanes' ``model``."""
    inline = nb.njit(**numba_options(inline="always"))
    flow_at = rebound(
        _flow_at, f"{prefix}_flow_at", inline,
        _closed_loop_at=model.closed_loop_at, _flow_distances=model.flow_distances,
    )  # fmt: skip
    src = _held_flow_field if held else _flow_field
    return rebound(src, f"{prefix}{src.__name__}", inline, _flow_at=flow_at, _reference=model.reference)


@functools.cache
def _identity_build(
    flags: frozenset, prefix: str, same_model: bool = False, lanes: bool = False
) -> KernelBackend:
    """:mod:`pdav.integrate.kernel_source` over :func:`_identity_flow_field` (or, with
    ``same_model``, :func:`_identity_same_flow_field`), the model source and the steps
    compiled with fastmath ``flags`` (the reductions without); ``lanes``: over the lanes'
    primitives (:func:`lane_primitives`)."""
    compile_fn = _compilers(flags)
    jit_inline = nb.njit(**numba_options(fastmath=set(flags)), inline="always")
    model = _model_build(flags, lanes)
    tag = "".join(sorted(x[:2] for x in flags)) + ("L" if lanes else "")
    field = None
    for src in (_identity_flow_field, _identity_same_flow_field)[: 1 + same_model]:
        field = rebound(
            src, f"{prefix}{tag}_{_digest()}{src.__name__}", jit_inline,
            closed_loop_at=model.closed_loop_at, flow_distances=model.flow_distances, identity_field=field,
        )  # fmt: skip
    return _kernel_build(model, field, compile_fn, f"{prefix}{tag}_{_digest()}_")


def _kernel_build(model: ModelBackend, field, compile_fn, prefix: str) -> KernelBackend:
    prims = {n: getattr(model, n) for n in equations.__all__ if n in vars(kernel_source)}
    prims.update(field=field, diag_zero=_zero6, diag_max=_max6, N_DIAG=6, LANE_STRIDE=lanes_source.BLOCK)
    return cast(KernelBackend, build_backend(kernel_source, prims, compile_fn, prefix=prefix))


#: The reductions of the batched loop: name -> (initial int row, initial float row, what
#: :func:`batch_run` returns them as). ``flow``: basin maps and sweeps; ``saddle``: the
#: manifold flows (:mod:`pdav.integrate.kernel_source` has their text).
REDUCTIONS = {
    "flow": ((-1, -1, -1), (math.inf, -math.inf)),
    "saddle": ((-1, -1, -1, -1), (math.inf, 0.0, 0.0)),
}
INTEGRATORS = ("rkmk4", "lgvi")


def _rkmk4_kernels(held: bool, reduction: str, identity: bool, same_model: bool) -> KernelBackend:
    """The RKMK4 kernels of :func:`batch_kernels`' build (its step, ``aux_of``, reductions)."""
    tag = f"{('is' if same_model else 'i') if identity else 'h' if held else ''}rkmk4_{reduction}_"
    if identity:  # the flags in the name too: Numba's cache key is the name, not the options
        tag += "".join(sorted(x[:2] for x in IDENTITY_FASTMATH[reduction])) + "_"
        return _identity_build(IDENTITY_FASTMATH[reduction], "b" + tag, same_model)
    return _build(_held_flow_field if held else _flow_field, 6, "b" + tag)


@functools.cache
def batch_kernels(
    integrator: str = "rkmk4",
    held: bool = False,
    reduction: str = "flow",
    identity: bool = False,
    same_model: bool = False,
) -> BatchBackend:
    """The batched loop (:mod:`pdav.integrate.batch_source`) built for one stepper
    (``"rkmk4"`` or ``"lgvi"``), reference (``held``: evaluated once; ``identity``: RKMK4
    only, held at ``R_d = I``, the args of :func:`_identity_flow_field`, or with
    ``same_model`` those of :func:`_identity_same_flow_field`) and reduction (``"flow"``,
    without samples, or ``"saddle"``, with samples). Builds compile on first use and are
    cached on disk."""
    if integrator not in INTEGRATORS or reduction not in REDUCTIONS or (identity and integrator != "rkmk4"):
        raise ValueError(f"no batched build for {integrator!r}, {reduction!r}, identity={identity}")
    tag = f"{('is' if same_model else 'i') if identity else 'h' if held else ''}{integrator}_{reduction}_"
    if integrator == "rkmk4":
        ks = _rkmk4_kernels(held, reduction, identity, same_model)
        step = ks.rkmk4_flow_step
    else:
        torque = _held_flow_torque if held else _flow_torque
        ks = _build(torque, 6, "b" + tag)  # aux_of and the reductions over the torque field
        step = _lgvi_build(torque, "l" + tag).lgvi_flow_step
    prims = {
        "step": step,
        "aux_of": ks.aux_of,
        "red_load": getattr(ks, f"{reduction}_load"),
        "reduce": getattr(ks, f"{reduction}_reduce"),
        "red_save": getattr(ks, f"{reduction}_save"),
        "store": ks.store_state if reduction == "saddle" else ks.store_none,
        "N_AUX": 3,
        "prange": range,  # threads run chunks side by side: no nested parallelism
    }
    return cast(BatchBackend, build_backend(batch_source, prims, _compile, prefix=f"B{tag}{_digest()}_"))


#: Rows of a reduction in the lanes' array, in the order of its tuple, and where each goes
#: in the integer and float rows :func:`flow_run` returns: ``(kind, column)``.
LANE_ROWS = {
    "flow": (("i", 0), ("i", 1), ("f", 0), ("i", 2), ("f", 1)),
    "saddle": (("f", 0), ("i", 0), ("i", 1), ("i", 2), ("i", 3), ("f", 1), ("f", 2)),
}


@functools.cache
def lane_kernels(
    held: bool = False, reduction: str = "flow", identity: bool = False, same_model: bool = False
) -> LanesBackend:
    """The batched RKMK4 loop in SIMD lanes (:mod:`pdav.integrate.lanes_source`) for one
    reference and reduction (the arguments of :func:`batch_kernels`), with that build's
    exact step for the lanes it redoes. Builds compile on first use and are cached on disk."""
    if reduction not in REDUCTIONS:
        raise ValueError(f"no lanes build for {reduction!r}")
    exact = _rkmk4_kernels(held, reduction, identity, same_model)
    tag = f"{('is' if same_model else 'i') if identity else 'h' if held else ''}_{reduction}_"
    flags = IDENTITY_FASTMATH[reduction] if identity else frozenset()
    if identity:
        tag += "".join(sorted(x[:2] for x in flags)) + "_"
        ks = _identity_build(flags, "L" + tag, same_model, lanes=True)
    else:
        model = _model_build(flags, True)
        field = _lane_field(held, model, f"L{tag}{_digest()}")
        ks = _kernel_build(model, field, _compilers(flags), f"L{tag}{_digest()}_")
    prims = {
        "step": ks.rkmk4_lane_step,
        "exact_step": exact.rkmk4_flow_step,
        "aux_of": exact.aux_of,
        "lane_load": getattr(ks, f"{reduction}_lane_load"),
        "reduce": getattr(ks, f"{reduction}_reduce"),
        "lane_save": getattr(ks, f"{reduction}_lane_save"),
        "store": ks.store_state if reduction == "saddle" else ks.store_none,
        "N_AUX": 3,
    }
    return cast(LanesBackend, build_backend(lanes_source, prims, _compile, prefix=f"LB{tag}{_digest()}_"))


@functools.cache
def lgvi_kernels(held: bool = False) -> LgviBackend:
    """:mod:`pdav.integrate.lgvi_source` over the closed loop's torque (its step callable
    from Python with tuples, for tests)."""
    return _lgvi_build(_held_flow_torque if held else _flow_torque, "lgvi_" if not held else "hlgvi_")


def _is_held(ref: np.ndarray) -> bool:
    """True when the reference table describes a constant reference: the paper's kind (the
    consistent one turns ``R_d`` at the spin) with every segment angle zero."""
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
#: The same for the LGVI, whose step costs about 6 RKMK4 steps.
LGVI_SLICE_STEPS = 40_000


#: ``(R_d, q_d, q_d_dot)`` of the reference held at ``R_d = I`` (eq:des)
_IDENTITY = ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))


def _args(packed, t0: float, integrator: str = "rkmk4") -> tuple[dict, tuple]:
    """The build (``batch_kernels`` keywords) and its args for the reference of ``packed``."""
    plant, model, gains, ref, r_start = packed
    if not _is_held(ref):
        return {"held": False}, tuple(packed)
    # the reference's state, once: the same numbers as evaluating it per step
    rs = _reference(float(t0), ref, r_start)
    r_d, q_d, q_d_dot, om_d, om_d_dot = rs
    zero = _IDENTITY[2]
    if integrator == "rkmk4" and (r_d, q_d, q_d_dot, om_d_dot) == (*_IDENTITY, zero) and om_d[:2] == zero[:2]:
        if np.array_equal(plant, model):  # a perfect controller model (the paper's)
            return {"held": True, "identity": True, "same_model": True}, (plant, gains, float(om_d[2]))
        return {"held": True, "identity": True}, (plant, model, gains, float(om_d[2]))
    return {"held": True}, (plant, model, gains, rs)


def flow_run(
    R0: np.ndarray,
    w0: np.ndarray,
    t0: float,
    h: float,
    par: float,
    n_steps: int,
    packed,
    *,
    integrator: str = "rkmk4",
    reduction: str = "flow",
    save_every: int = 0,
    stop=None,
    lanes: bool = True,
) -> tuple[np.ndarray, ...]:
    """Batched flows of the closed loop through the one batched loop (one core; callers
    thread chunks).

    ``R0`` (B, 3, 3), ``w0`` (B, 3), ``n_steps`` steps of ``h`` (s, negative: backward) from
    ``t0``; ``packed`` from :func:`pack`; ``par`` the reduction's parameter (its tolerance or
    threshold). ``save_every > 0`` stores the states ``i = 0, save_every, ...`` (``n_steps``
    a multiple of it) with their aux. Returns ``(R (B, 3, 3), w (B, 3), ired, fred, samples
    (B, n_steps // save_every + 1, 15): R, w, aux; empty without samples, aux_end (B, 3))``
    with ``aux = (d_desired, d_saddle, Psi)``. The kernel releases the GIL; the horizon is
    advanced in slices of about :data:`SLICE_STEPS` trajectory-steps, and ``stop()`` (if
    given) is asked between slices: when it returns true a :class:`KeyboardInterrupt` is
    raised. ``lanes``: RKMK4 runs in SIMD lanes (:func:`lane_kernels`; the default), else one
    trajectory after another (:func:`batch_kernels`, the LGVI's loop); the same numbers to
    rounding.
    """
    build, args = _args(packed, t0, integrator)
    if lanes and integrator == "rkmk4":
        return _lanes_run(R0, w0, t0, h, par, n_steps, build, args, reduction, save_every, stop)
    k = batch_kernels(integrator, reduction=reduction, **build)
    b = R0.shape[0]
    R = np.ascontiguousarray(np.asarray(R0, dtype=np.float64).reshape(b, 9)).copy()
    w = np.ascontiguousarray(np.asarray(w0, dtype=np.float64)).copy()
    i_init, f_init = REDUCTIONS[reduction]
    ired = np.tile(np.asarray(i_init, dtype=np.int64), (b, 1))
    fred = np.tile(np.asarray(f_init, dtype=np.float64), (b, 1))
    S, aux_end = _outputs(b, n_steps, save_every)
    slice_steps = LGVI_SLICE_STEPS if integrator == "lgvi" else SLICE_STEPS
    per_call = max(1, slice_steps // max(b, 1))
    t0, h, par, save_every = float(t0), float(h), float(par), int(save_every)
    _sliced(
        lambda i, n: k.batch_chunk(R, w, t0, i, n, h, args, par, ired, fred, S, save_every),
        n_steps,
        per_call,
        stop,
    )
    k.batch_final(R, w, t0, int(n_steps), h, args, par, ired, fred, S, save_every, aux_end)
    return R.reshape(b, 3, 3), w, ired, fred, S, aux_end


def _outputs(b: int, n_steps: int, save_every: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples' array ``(b, n_steps // save_every + 1, 15)`` (empty without samples)
    and ``aux_end`` ``(b, 3)`` of :func:`flow_run`."""
    if save_every <= 0:
        return np.empty((0, 0, 0)), np.empty((b, 3))
    if n_steps % save_every:
        raise ValueError("n_steps must be a multiple of save_every")
    return np.full((b, n_steps // save_every + 1, 15), np.nan), np.empty((b, 3))


def _lane_args(build: dict, args: tuple) -> tuple:
    """The kernels' args with the plant, model and gains arrays as tuples: the lanes' loop
    then reads no parameter array that LLVM would have to check against its stores before
    it vectorizes (the reference table of a moving reference stays an array: a tuple's
    length would be part of the build)."""
    n = len(args) if build["held"] else 3
    return tuple(
        tuple(map(float, a)) if i < n and isinstance(a, np.ndarray) else a for i, a in enumerate(args)
    )


def _lanes_run(R0, w0, t0, h, par, n_steps, build, args, reduction, save_every, stop):
    """:func:`flow_run` on the lanes (:func:`lane_kernels`): the same inputs and outputs."""
    k = lane_kernels(reduction=reduction, **build)
    b = R0.shape[0]
    X = lane_array(R0, w0, reduction)
    S, aux_end = _outputs(b, n_steps, save_every)
    per_call = max(1, SLICE_STEPS // max(b, 1))
    t0, h, par, save_every = float(t0), float(h), float(par), int(save_every)
    args = _lane_args(build, args)
    _sliced(lambda i, n: k.lanes_chunk(X, b, t0, i, n, h, args, par, S, save_every), n_steps, per_call, stop)
    k.lanes_final(X, b, t0, int(n_steps), h, args, par, S, save_every, aux_end)
    rows = LANE_ROWS[reduction]
    n_rows, lanes = lanes_source.RED + len(rows), lanes_source.BLOCK
    out = X.reshape(-1, n_rows, lanes).transpose(0, 2, 1).reshape(-1, n_rows)[:b]
    ired = np.empty((b, sum(kind == "i" for kind, _ in rows)), dtype=np.int64)
    fred = np.empty((b, len(rows) - ired.shape[1]))
    for r, (kind, col) in enumerate(rows):
        (ired if kind == "i" else fred)[:, col] = out[:, lanes_source.RED + r]
    return out[:, :9].reshape(b, 3, 3).copy(), out[:, 9:12].copy(), ired, fred, S, aux_end


def lane_array(R0: np.ndarray, w0: np.ndarray, reduction: str) -> np.ndarray:
    """The lanes' flat array (:mod:`pdav.integrate.lanes_source`) holding the states ``R0``
    (B, 3, 3), ``w0`` (B, 3) and the reduction's initial rows, blocks of
    :data:`~pdav.integrate.lanes_source.BLOCK` lanes, the last padded with its last
    trajectory (finite, unused)."""
    b = R0.shape[0]
    rows = LANE_ROWS[reduction]
    n_rows, lanes = lanes_source.RED + len(rows), lanes_source.BLOCK
    n_blocks = -(-b // lanes)
    state = np.empty((n_blocks * lanes, n_rows))  # (block, lane, row), transposed below
    state[:b, :9] = np.asarray(R0, dtype=np.float64).reshape(b, 9)
    state[:b, 9:12] = np.asarray(w0, dtype=np.float64)
    state[b:, :12] = state[b - 1, :12]
    state[:, lanes_source.FLAG] = 0.0
    init = dict(zip("if", REDUCTIONS[reduction], strict=True))
    for r, (kind, col) in enumerate(rows):
        state[:, lanes_source.RED + r] = init[kind][col]
    return np.ascontiguousarray(state.reshape(n_blocks, lanes, n_rows).transpose(0, 2, 1)).reshape(-1)


def _sliced(call, n_steps: int, per_call: int, stop) -> None:
    """``call(i, n)`` over steps ``0 .. n_steps`` in slices of ``per_call`` steps, asking
    ``stop()`` between slices (true: :class:`KeyboardInterrupt`)."""
    i = 0
    while i < n_steps:
        n = min(per_call, n_steps - i)
        call(int(i), int(n))
        i += n
        if stop is not None and stop():
            raise KeyboardInterrupt


def batch_run(
    R0: np.ndarray,
    w0: np.ndarray,
    t0: float,
    h: float,
    tol: float,
    n_steps: int,
    packed,
    *,
    integrator: str = "rkmk4",
    stop=None,
    lanes: bool = True,
):
    """Batched flows reduced for basin maps and sweeps (:func:`flow_run`, reduction ``flow``).

    Returns ``(R, w, first, last_out, d_min, i_min, psi_max, d_final)`` with step indices as
    integers (``-1`` for never), as the JAX engine does.
    """
    R, w, ired, fred, _, aux_end = flow_run(
        R0, w0, t0, h, tol, n_steps, packed, integrator=integrator, stop=stop, lanes=lanes
    )
    return R, w, ired[:, 0], ired[:, 1], fred[:, 0], ired[:, 2], fred[:, 1], aux_end[:, 0]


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


@_jit
def control_at(t, R, w, model, gains, ref, r_start):
    """eq:u at one state, for a loop that another program steps: the control torque ``(u1,
    u2, u3)`` (N m, body) at time ``t`` (s), attitude ``R`` (9,) row-major and body rate
    ``w`` (3,) (arrays: no tuple to box per call)."""
    Rt = (R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8])
    r_d, q_d, q_d_dot, om_d, om_d_dot = _reference(t, ref, r_start)
    u, _ = _control_torque(model, gains, Rt, (w[0], w[1], w[2]), r_d, q_d, q_d_dot, om_d, om_d_dot)
    return u


@_jit
def control_into(t, xmat, qvel, qfrc, body, dof, extra, u_out, model, gains, ref, r_start):
    """The MuJoCo adapter's step (:class:`pdav.interop.mujoco.PdavController`), in place on
    MuJoCo's arrays: ``qfrc[dof:dof+3] = u + external_torque(extra, R, w)`` with ``R =
    xmat[body]`` and ``w = qvel[dof:dof+3]``; ``u`` (eq:u) also goes to ``u_out``. ``extra``
    is a packed plant holding only the torques MuJoCo's model does not (the friction it
    cannot hold as joint damping), so that term comes from the model source too."""
    R = xmat[body]
    w = qvel[dof : dof + 3]
    u = control_at(t, R, w, model, gains, ref, r_start)
    Rt = (R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8])
    e = _external_torque(extra, Rt, (w[0], w[1], w[2]))
    for i in range(3):
        u_out[i] = u[i]
        qfrc[dof + i] = u[i] + e[i]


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


def load_kernels(
    packed,
    t0: float,
    integrator: str = "rkmk4",
    reduction: str = "flow",
    save: bool = False,
    lanes: bool = True,
) -> None:
    """Build the kernels :func:`flow_run` takes for ``packed`` and load them (from Numba's
    disk cache, or compile them) in this thread, by one step of one trajectory. Threads
    that start together would each wait to load them: on the paper's basin map of 2000
    points this made the first map in a process 2.6 s against 1.5 s."""
    every = 1 if save else 0
    flow_run(np.eye(3)[None], np.zeros((1, 3)), t0, 1e-9, 1.0, 1, packed,
             integrator=integrator, reduction=reduction, save_every=every, lanes=lanes)  # fmt: skip


def threaded_flow_run(R0: np.ndarray, w0: np.ndarray, *args, threads: int | None = None, **kw):
    """:func:`flow_run` with the rows split into ``threads`` chunks run side by side (the
    kernels release the GIL; default one per core), outputs concatenated in row order.

    An exception in the caller's thread (Ctrl-C) sets the chunks' ``stop``: each then ends
    after its current slice instead of running to the horizon.
    """
    import os
    import threading
    from concurrent.futures import ThreadPoolExecutor

    n = R0.shape[0]
    threads = max(1, min(threads or os.cpu_count() or 1, n))
    if threads == 1:
        return flow_run(R0, w0, *args, **kw)
    t0, packed = args[0], args[4]
    opts = {k: kw[k] for k in ("integrator", "reduction", "lanes") if k in kw}
    load_kernels(packed, t0, save=kw.get("save_every", 0) > 0, **opts)
    stop = threading.Event()
    parts = np.array_split(np.arange(n), threads)
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futs = [pool.submit(flow_run, R0[ix], w0[ix], *args, stop=stop.is_set, **kw) for ix in parts]
        try:
            outs = [f.result() for f in futs]
        except BaseException:
            stop.set()
            raise
    return tuple(np.concatenate(x) for x in zip(*outs, strict=True))
