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

from pdav._backend_types import SampledBackend
from pdav._rebind import build_backend, source_digest
from pdav.integrate import kernel_source, sampled_source
from pdav.model import backends, equations
from pdav.model.backends import numba_backend, numba_options
from pdav.model.implementation import noise_samples
from pdav.model.params import Scenario

__all__ = ["sampled_kernels", "sampled_kernels_with", "PackedRun", "pack_run", "run_packed"]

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
    return source_digest(*backends.model_modules(), kernel_source, sampled_source, sys.modules[__name__])


@functools.cache
def _held_step() -> Callable:
    """RKMK4 over the held-command plant, :func:`pdav.integrate.kernel_source.rkmk4_step`."""
    prims = {n: getattr(_NB, n) for n in equations.__all__ if n in vars(kernel_source)}
    prims.update(field=_held_field)

    def step_compile(f):
        return _jit_inline(f) if f.__name__ == "rkmk4_step" else _jit(f)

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


def _run_rows(
    rows: Sequence[PackedRun], n: int, kernels: SampledBackend | None = None
) -> tuple[np.ndarray, ...]:
    """Run rows that share their arrays' shapes with one kernel call."""
    b = len(rows)
    ins = [np.ascontiguousarray(np.stack([getattr(r, k) for r in rows])) for k in _FIELDS]
    outs = (
        np.empty((b, n + 1, 9)),
        np.empty((b, n + 1, 3)),
        np.empty((b, n + 1)),
        np.empty((b, n + 1, 3)),
        np.empty((b, n, 3)),
        np.empty((b, n, 3)),
        np.empty((b, n, 3)),
        np.empty((b, n, 3)),
    )
    done = np.zeros(b, dtype=np.int64)
    args = (*ins, *outs, done)
    (sampled_kernels() if kernels is None else kernels).sampled_rows(*args)
    return (*outs, done)


def run_packed(
    rows: Sequence[PackedRun],
    n: int,
    *,
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    kernels: SampledBackend | None = None,
) -> tuple[np.ndarray, ...]:
    """Run packed rows on ``workers`` threads (default: the CPUs this process may use).

    Returns ``(R, w, Psi, e_omega, u, torque, torque_peak, omega_meas, done)`` stacked over the rows in
    their order. Rows are grouped by the shapes of their arrays (a reference with more
    segments has a longer table); ``progress(k)`` gets the number of rows finished;
    ``kernels``: another build of the loop (:func:`sampled_kernels_with`).
    """
    b = len(rows)
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    # one task per few rows: threads stay busy, and progress moves
    per = max(1, min(16, math.ceil(b / max(1, 4 * workers))))
    tasks: list[list[int]] = []
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        groups.setdefault(tuple(getattr(r, k).shape for k in _FIELDS), []).append(i)
    for idx in groups.values():
        tasks += [idx[j : j + per] for j in range(0, len(idx), per)]
    results: list = [None] * b
    finished = 0
    if kernels is None:
        kernels = sampled_kernels()  # built here, once: not by each pool thread at its first call
    if len(tasks) == 1 or workers <= 1:
        pool_map: Callable[..., Iterator[Any]] = map
        pool = None
    else:
        pool = ThreadPoolExecutor(max_workers=workers)
        pool_map = pool.map
    try:
        for idx, out in zip(
            tasks, pool_map(lambda ix: _run_rows([rows[i] for i in ix], n, kernels), tasks), strict=True
        ):
            for j, i in enumerate(idx):
                results[i] = tuple(o[j] for o in out)
            finished += len(idx)
            if progress is not None:
                progress(finished)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    return tuple(np.stack([r[k] for r in results]) for k in range(9))
