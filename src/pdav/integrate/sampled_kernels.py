"""Numba kernels of the sampled loop, built from the one model source: the fast path.

The held-command plant is :func:`pdav.model.equations.held_omega_dot`; its RKMK4 step is
:func:`pdav.integrate.kernel_source.rkmk4_step` rebuilt over it, and the sample loop is
:mod:`pdav.integrate.sampled_source`, both compiled here (cached on disk, with the sources'
digest in the names so that a changed model never loads a stale kernel). A run costs the
same arithmetic as the JAX form of :mod:`pdav.integrate.sampled` without XLA's per-kernel
dispatch: about 9x faster on the paper scenario (``benchmarks/bench_sampled.py``).

:func:`pack_run` packs a scenario into per-row arrays, :func:`run_packed` runs rows on a thread pool
(the kernel releases the GIL), rows grouped by the shape of their reference table.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import types
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, cast

import numba as nb
import numpy as np

from pdav._backend_types import SampledBackend, SampledLanesBackend
from pdav._rebind import build_backend, rebound, source_digest
from pdav.integrate import kernel_source, sampled_lanes_source, sampled_source
from pdav.model import backends, equations
from pdav.model.backends import numba_backend, numba_options
from pdav.model.implementation import noise_samples
from pdav.model.params import Scenario

__all__ = [
    "sampled_kernels",
    "sampled_kernels_with",
    "sampled_lane_kernels",
    "PackedRun",
    "pack_run",
    "run_packed",
]

_NB = numba_backend()
_jit = nb.njit(**numba_options())
_jit_inline = nb.njit(**numba_options(inline="always"))
_held_omega_dot = _NB.held_omega_dot


@_jit_inline
def _held_field(s, R, w, args):
    """eq:eom_1 under the held command, ``s`` s into the hold; no diagnostics."""
    plant, z0, c, act, lag, slew = args
    return _held_omega_dot(plant, R, w, z0, c, s, act, lag, slew), 0.0


@functools.cache
def _digest() -> str:
    # every module whose text reaches the compiled code: Numba's cache checks only the caller's file
    return source_digest(
        *backends.model_modules(), kernel_source, sampled_source, sampled_lanes_source,
        sys.modules[__name__],
    )  # fmt: skip


@functools.cache
def _held_step() -> Callable:
    """RKMK4 over the held-command plant, :func:`pdav.integrate.kernel_source.rkmk4_step`."""
    prims = {n: getattr(_NB, n) for n in equations.__all__ if n in vars(kernel_source)}
    prims.update(field=_held_field)

    inline = {"rkmk4_step", "rkmk4_stage", "rkmk4_combine"}

    def step_compile(f):
        return _jit_inline(f) if f.__name__ in inline else _jit(f)

    return build_backend(kernel_source, prims, step_compile, prefix=f"held_{_digest()}_").rkmk4_step


def _loop_build(control: Callable | None, jit: Callable, prefix: str) -> SampledBackend:
    prims = {n: getattr(_NB, n) for n in equations.__all__ if n in vars(sampled_source)}
    prims["rkmk4_step"] = _held_step()
    if control is not None:
        prims["control_torque"] = control

    def compile_fn(f):
        return _jit_inline(f) if f.__name__ == "hold" else jit(f)

    return cast(SampledBackend, build_backend(sampled_source, prims, compile_fn, prefix=prefix))


@functools.cache
def sampled_kernels() -> SampledBackend:
    """The compiled sample loop (:func:`~pdav.integrate.sampled_source.sampled_run`, ``_rows``)."""
    return _loop_build(None, _jit, f"smp_{_digest()}_")


@functools.cache
def sampled_kernels_with(single: bool) -> SampledBackend:
    """The sample loop with the C export's law in place of the model's eq:u
    (:func:`pdav.integrate.c_controller.c_control_torque`; ``single``: its float build). Its
    rows' ``model`` is the controller's entry (:func:`pdav.integrate.c_controller.entry_row`):
    the address is data, so the build is cached on disk like :func:`sampled_kernels`."""
    from pdav.integrate import c_controller

    tag = f"smp_sil{'32' if single else '64'}_{_digest()}{source_digest(c_controller)}_"
    return _loop_build(c_controller.c_control_torque(single), _jit, tag)


def _lane_plant() -> Callable:
    """``lane_plant(W, j)``: the plant rows of lane ``j`` of a block as one tuple, generated
    from the plant's layout (Numba builds a fixed-length tuple only from its elements
    written out, and a view of the strided rows would cost reference counting per lane).
    Inlined into its callers at Numba's level, so it needs no cache of its own."""
    from pdav.model.layout import PLANT_SIZE

    block, first = sampled_lanes_source.BLOCK, sampled_lanes_source.PLANT
    items = ", ".join(f"W[j + {(first + r) * block}]" for r in range(PLANT_SIZE))
    namespace: dict[str, Any] = {}
    exec(f"def lane_plant(W, j):\n    return ({items},)\n", namespace)
    return nb.njit(**{**numba_options(inline="always"), "cache": False})(namespace["lane_plant"])


@functools.cache
def sampled_lane_kernels() -> SampledLanesBackend:
    """The sample loop in SIMD lanes (:mod:`pdav.integrate.sampled_lanes_source`): the
    period's steps over the lanes' model, the per-sample work and the redone steps over
    the model itself. Cached on disk."""
    from pdav.integrate import compiled

    tag = f"smpL_{_digest()}"
    model = compiled.lane_model()
    # held_omega_dot and its actuator inlined at Numba's level: left to LLVM, they stayed
    # calls (too big to inline), and a call in the lanes' loop stops its vectorizer
    axis = rebound(model.actuator_axis, f"{tag}_actuator_axis", _jit_inline)
    held = rebound(model.held_omega_dot, f"{tag}_held_omega_dot", _jit_inline, actuator_axis=axis)
    field = rebound(_held_field, f"{tag}_held_field", _jit_inline, _held_omega_dot=held)
    lanes = compiled.lane_step_build(field, f"{tag}_")
    one = sampled_kernels()  # the per-sample work: the one-run loop's own functions
    prims = {n: getattr(one, n) for n in ("sample_state", "sample_command", "actuator_period", "fill_nan")}
    prims.update(step=lanes.rkmk4_lane_step, exact_step=_held_step(), lane_plant=_lane_plant())
    inline = {"lane_state", "lane_args", "lane_time"}

    def compile_fn(f):
        return _jit_inline(f) if f.__name__ in inline else _jit(f)

    return cast(SampledLanesBackend, build_backend(sampled_lanes_source, prims, compile_fn, prefix=f"{tag}_"))


class PackedRun(types.SimpleNamespace):
    """One scenario's sampled loop as the kernel's flat arrays (see :mod:`~pdav.integrate.sampled_source`)."""


def pack_run(sc: Scenario, n: int, steps: int) -> PackedRun:
    """Pack the sampled loop of ``sc`` for ``n`` periods of ``steps`` RKMK4 steps each."""
    from pdav.integrate.sampled_layout import actuator_vector, hold_layout, sensor_vector
    from pdav.integrate.simulate import initial_state
    from pdav.model.arrays import pack_scenario

    impl = sc.sampled_implementation
    act = sc.actuator
    lay = hold_layout(impl, act, steps)
    act_arr = actuator_vector(act)
    sens_arr = sensor_vector(sc.sensors, impl.sample_rate)
    lay_arr = np.array([lay.lag, lay.rate, lay.n_buffer, lay.split, lay.m1, lay.m2], dtype=np.int64)
    R0, w0 = initial_state(sc)
    plant, model, gains, ref, r_start = pack_scenario(sc)  # NumPy: no JAX on this path
    return PackedRun(
        R0=np.asarray(R0, dtype=float).reshape(9),
        w0=np.asarray(w0, dtype=float),
        plant=plant,
        model=model,
        gains=gains,
        ref=ref,
        r_start=r_start,
        act=act_arr,
        sens=sens_arr,
        lay=lay_arr,
        timing=np.array([impl.period, impl.delay_periods[1]]),
        noise=noise_samples(sc.sensors, n),
    )


_FIELDS = ("R0", "w0", "plant", "model", "gains", "ref", "r_start", "act", "sens", "lay", "timing", "noise")


def _outputs(b: int, n: int) -> tuple[np.ndarray, ...]:
    """The sampled loop's outputs for ``b`` runs of ``n`` periods, and their ``done``."""
    return (
        np.empty((b, n + 1, 9)),
        np.empty((b, n + 1, 3)),
        np.empty((b, n + 1)),
        np.empty((b, n + 1, 3)),
        np.empty((b, n, 3)),
        np.empty((b, n, 3)),
        np.empty((b, n, 3)),
        np.empty((b, n, 3)),
        np.zeros(b, dtype=np.int64),
    )


def _run_rows(
    rows: Sequence[PackedRun],
    n: int,
    kernels: SampledBackend | None = None,
    lanes: bool = False,
    outs: tuple[np.ndarray, ...] | None = None,
) -> tuple[np.ndarray, ...]:
    """Run rows that share their arrays' shapes with one kernel call (``lanes``: in SIMD
    lanes, :func:`sampled_lane_kernels`; the rows then share their actuator's kind too),
    into ``outs`` (:func:`_outputs`' arrays, or views of them; default: new ones)."""
    ins = [np.ascontiguousarray(np.stack([getattr(r, k) for r in rows])) for k in _FIELDS]
    outs = _outputs(len(rows), n) if outs is None else outs
    args = (*ins, *outs)
    if lanes:
        lag, slew = bool(rows[0].lay[0]), bool(rows[0].lay[1])
        sampled_lane_kernels().sampled_lanes_rows(*(*args, lag, slew))
    else:
        (sampled_kernels() if kernels is None else kernels).sampled_rows(*args)
    return outs


#: The fewest runs of one kind (arrays' shapes, actuator) that go to the SIMD lanes: one
#: block. Fewer run one after another, on the kernel every sampled run has compiled anyway
#: (and a program with a handful of runs is spared the lanes' 30 s build): a block costs
#: as much as some 3.6 single runs however few of its lanes are used (the lanes run 9x the
#: single loop's steps per second, Zen 5, one thread: ``python benchmarks/bench_sampled_lanes.py``).
#: The numbers are the same either way, bit for bit.
LANES_MIN = sampled_lanes_source.BLOCK


def run_packed(
    rows: Sequence[PackedRun],
    n: int,
    *,
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    kernels: SampledBackend | None = None,
    lanes: bool = True,
) -> tuple[np.ndarray, ...]:
    """Run packed rows on ``workers`` threads (default: the CPUs this process may use).

    Returns ``(R, w, Psi, e_omega, u, torque, torque_peak, omega_meas, done)`` stacked over the rows in
    their order. Rows are grouped by the shapes of their arrays (a reference with more
    segments has a longer table) and their actuator's kind; a group of at least
    :data:`LANES_MIN` runs goes through the SIMD lanes (``lanes``; the model's law only),
    in tasks of one block. ``progress(k)`` gets the number of rows finished;
    ``kernels``: another build of the loop (:func:`sampled_kernels_with`), one run after another.
    """
    b = len(rows)
    bad = [i for i, r in enumerate(rows) if r.noise.shape[0] != n]
    if bad:  # the kernels take n from the noise: a row packed for more periods would write past its outputs
        raise ValueError(f"rows {bad[:5]} were packed for another number of periods than n = {n}")
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    # one task per few rows: threads stay busy, and progress moves
    per = max(1, min(16, math.ceil(b / max(1, 4 * workers))))
    tasks: list[tuple[list[int], bool]] = []
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        key = (*(getattr(r, k).shape for k in _FIELDS), bool(r.lay[0]), bool(r.lay[1]))
        groups.setdefault(key, []).append(i)
    block = sampled_lanes_source.BLOCK
    for idx in groups.values():
        in_lanes = lanes and kernels is None and len(idx) >= LANES_MIN
        step = block if in_lanes else per
        tasks += [(idx[j : j + step], in_lanes) for j in range(0, len(idx), step)]
    full = _outputs(b, n)
    finished = 0
    # built here, once: not by each pool thread at its first call
    if kernels is None:
        kernels = sampled_kernels()
    if any(in_lanes for _, in_lanes in tasks):
        sampled_lane_kernels()
    if len(tasks) == 1 or workers <= 1:
        pool_map: Callable[..., Iterator[Any]] = map
        pool = None
    else:
        pool = ThreadPoolExecutor(max_workers=workers)
        pool_map = pool.map

    def run(task: tuple[list[int], bool]) -> None:
        ix, in_lanes = task
        contiguous = ix == list(range(ix[0], ix[-1] + 1))
        # a run of consecutive rows writes into the result in place (a copy of 10^8 values
        # per output, made while the other threads wait, cost 20 % of a campaign's time)
        views = tuple(o[ix[0] : ix[-1] + 1] for o in full) if contiguous else None
        out = _run_rows([rows[i] for i in ix], n, kernels, in_lanes, views)
        if not contiguous:
            for o, part in zip(full, out, strict=True):
                o[ix] = part

    try:
        for (idx, _), _done in zip(tasks, pool_map(run, tasks), strict=True):
            finished += len(idx)
            if progress is not None:
                progress(finished)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    return full
