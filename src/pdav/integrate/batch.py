"""Batched closed-loop flows: many initial states integrated together, reduced on the fly.

Thousands to millions of initial states ``(R0, omega0)`` are advanced with the same
fixed-step Lie-group integrators as the single-trajectory path (``settings.method``:
RKMK4 or the LGVI). Nothing is stored per step: each trajectory carries its state and a
handful of running reductions of the distance metric eq:dmet

    d((q1, w1), (q2, w2)) = Psi(q1, q2) + |w1 - w2|,  Psi(q1, q2) = 1 - q1 . q2 (eq:psi)

to the desired state ``(q_d(t), omega_d(t))`` and to the antipodal saddle
``(-q_d(t), -omega_d(t))`` (eq:anti): the first time the desired distance drops below a
tolerance, the time after which it stays below it, the closest approach to the saddle and
when it happened. Memory is therefore bounded by the chunk size, not by the batch or the
horizon.

Two engines give the same numbers to rounding (``FlowSettings.engine``):

- ``numba`` (the default): pdav's one batched loop (:mod:`pdav.integrate.batch_source`),
  built by :mod:`pdav.integrate.compiled` with this module's reduction (``flow_*`` of
  :mod:`pdav.integrate.kernel_source`); :mod:`pdav.analysis.flows.manifold` uses the same loop
  with its saddle reduction and stored samples. One compiled loop per trajectory with the
  state in registers; chunks run on threads (the kernel releases the GIL) or Dask workers.
- ``jax``: the stepper of ``STEPPERS[method]`` vmapped over a chunk inside one
  ``lax.scan`` (autodiff, GPUs). On the CPU a single trajectory through XLA costs ~8 us
  per RKMK4 step, almost all of it the launch overhead of a few hundred small kernels;
  vmapping a chunk turns every kernel into a loop over the chunk, so the overhead is paid
  once per chunk and step (``benchmarks/bench_batch.py``; :func:`memory_per_trajectory`
  reports what XLA allocates for one chunk). The same code runs on a GPU when JAX sees
  one.

All arithmetic is float64 on every backend. The Numba engine's path imports no JAX (its
parameters come from :func:`pdav.model.arrays.pack_scenario`, its geometry from
:mod:`pdav.so3_array`; importing JAX costs about 1 s): JAX is imported where the JAX engine,
:class:`~pdav.model.closed_loop.LoopArrays` or the JAX helpers are used.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from pdav import so3_array
from pdav._results import Result
from pdav.errors import ParameterError
from pdav.model.backends import jax_backend
from pdav.model.params import Scenario

if TYPE_CHECKING:  # JAX is imported where it is used (see the module docstring)
    import pdav._jax  # noqa: F401  (float64 before any JAX use; so in each function below)

    from jax import Array

    from pdav.model.closed_loop import LoopArrays

__all__ = [
    "FlowSettings",
    "BatchResult",
    "dmet",
    "flow_field",
    "batch_flow",
    "batch_flow_chunk",  # noqa: F822  (module __getattr__: jitted on first use)
    "chunk_tasks",
    "finish",
    "memory_per_trajectory",
    "rotation_from_e3",
]


ENGINES = ("auto", "numba", "jax")


def _steppers() -> dict:
    """:data:`pdav.integrate.STEPPERS` (JAX), imported when a method is looked up there."""
    from pdav.integrate import STEPPERS

    return STEPPERS


#: the steppers the Numba engine has (:data:`pdav.integrate.compiled.INTEGRATORS`)
NUMBA_METHODS = ("rkmk4", "lgvi")


@dataclasses.dataclass(frozen=True)
class FlowSettings:
    """How a batch is integrated and reduced.

    Attributes:
        horizon: integration time (s); rounded to a whole number of steps.
        step: fixed step ``h`` (s).
        tol: tolerance on the eq:dmet distance to the desired state that counts as
            "converged" (eq:dmet mixes the dimensionless Psi with rad/s; the paper does so).
        saddle_radius: eq:dmet distance to the antipodal saddle that counts as "passed
            near the saddle".
        chunk_size: trajectories integrated together; bounds the memory.
        method: stepper name in :data:`pdav.integrate.STEPPERS`.
        unroll: ``lax.scan`` unroll factor of the step loop (JAX engine).
        t0: start time (s).
        engine: ``"numba"`` (the one batched loop of :mod:`pdav.integrate.batch_source`,
            compiled by :mod:`pdav.integrate.compiled`: one loop per trajectory, state in
            registers; ``rkmk4`` and ``lgvi``), ``"jax"`` (vmapped ``lax.scan``: autodiff,
            GPUs) or ``"auto"`` (Numba for the methods it has, JAX otherwise). Same numbers
            to rounding.
        lanes: the Numba engine's RKMK4 runs many trajectories side by side in SIMD lanes
            (:mod:`pdav.integrate.lanes_source`; ``False``: one after another, the loop of
            :mod:`pdav.integrate.batch_source`, as before issue 26). Same numbers to
            rounding; the LGVI always runs one after another.
    """

    horizon: float = 0.1
    step: float = 5e-6
    tol: float = 1e-3
    saddle_radius: float = 1e-2
    chunk_size: int = 512
    method: str = "rkmk4"
    unroll: int = 1
    t0: float = 0.0
    engine: str = "auto"
    lanes: bool = True

    def __post_init__(self) -> None:
        for name in ("horizon", "step", "tol", "saddle_radius"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "must be a positive finite number")
        if not math.isfinite(self.t0):
            raise ParameterError("t0", self.t0, "must be finite")
        for name in ("chunk_size", "unroll"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ParameterError(name, v, "must be a positive integer")
        if self.method not in NUMBA_METHODS and self.method not in _steppers():
            raise ParameterError(
                "method", self.method, f"must be one of {sorted(_steppers())} (pdav.integrate.STEPPERS)"
            )
        if self.n_steps < 1:
            raise ParameterError("horizon", self.horizon, f"must be at least one step ({self.step} s)")
        if not isinstance(self.lanes, bool):
            raise ParameterError("lanes", self.lanes, "must be True or False")
        if self.engine not in ENGINES:
            raise ParameterError("engine", self.engine, f"must be one of {list(ENGINES)}")
        if self.engine == "numba" and self.method not in NUMBA_METHODS:
            raise ParameterError(
                "engine", self.engine, f"the Numba engine runs {list(NUMBA_METHODS)} only; use engine='jax'"
            )

    @property
    def resolved_engine(self) -> str:
        """The engine that runs: ``auto`` is Numba for the methods it has, JAX otherwise."""
        if self.engine != "auto":
            return self.engine
        return "numba" if self.method in NUMBA_METHODS else "jax"

    @property
    def n_steps(self) -> int:
        """Number of fixed steps: ``round(horizon / step)``."""
        return int(round(self.horizon / self.step))


@dataclasses.dataclass(frozen=True)
class BatchResult(Result):
    """Per-trajectory reductions of a batched flow (NumPy arrays, leading axis = batch).

    ``t_reach``: first time (s) the eq:dmet distance to the desired state is below ``tol``
    (NaN if never). ``t_settle``: time (s) after which it stays below ``tol`` up to the
    horizon (NaN if not converged at the end). ``converged``: below ``tol`` at the horizon.
    ``d_final``: distance to the desired state at the horizon. ``d_saddle_min`` and
    ``t_saddle_min``: closest eq:dmet approach to the antipodal saddle and its time (s).
    ``near_saddle``: ``d_saddle_min < saddle_radius``. ``psi_max``: the largest pointing
    error eq:psi along the way (2 = pointing exactly away from ``q_d``; above ``Psi(0)``
    the trajectory first moved away from the target). ``R``, ``omega``: final state.
    ``orthogonality``: ``|R^T R - I|_F`` at the horizon (SO(3) drift).
    ``steps``: integration steps of all trajectories (for steps/s figures).
    """

    t_reach: np.ndarray
    t_settle: np.ndarray
    converged: np.ndarray
    d_final: np.ndarray
    d_saddle_min: np.ndarray
    t_saddle_min: np.ndarray
    near_saddle: np.ndarray
    psi_max: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    orthogonality: np.ndarray
    steps: int

    def to_xarray(self) -> Any:
        """The reductions along a ``trajectory`` dimension, with units (eq:dmet adds the
        dimensionless ``Psi`` to a rate in rad/s, as the paper does: its unit says so)."""
        import xarray as xr

        axis = ["1", "2", "3"]
        dmet = "1 + rad s-1 (eq:dmet)"
        spec = {
            "t_reach": ("s", "first time eq:dmet to the desired state is below tol"),
            "t_settle": ("s", "time after which eq:dmet stays below tol"),
            "converged": ("1", "below tol at the horizon"),
            "d_final": (dmet, "eq:dmet to the desired state at the horizon"),
            "d_saddle_min": (dmet, "closest eq:dmet approach to the antipodal saddle"),
            "t_saddle_min": ("s", "time of the closest approach to the saddle"),
            "near_saddle": ("1", "closest approach below the saddle radius"),
            "psi_max": ("1", "largest pointing error eq:psi"),
            "orthogonality": ("1", "|R^T R - I|_F at the horizon"),
        }
        data: dict[str, tuple[str | tuple[str, ...], np.ndarray, dict[str, str]]]
        data = {k: ("trajectory", np.asarray(getattr(self, k)), {"units": u, "long_name": t})
                for k, (u, t) in spec.items()}  # fmt: skip
        data["R"] = (
            ("trajectory", "row", "col"),
            np.asarray(self.R),
            {"units": "1", "long_name": "final attitude"},
        )
        data["omega"] = (("trajectory", "axis"), np.asarray(self.omega),
                         {"units": "rad s-1", "long_name": "final body rate"})  # fmt: skip
        return xr.Dataset(
            data, coords={"axis": axis, "row": axis, "col": axis}, attrs={"steps": int(self.steps)}
        )


def dmet(q1: Array, w1: Array, q2: Array, w2: Array) -> Array:
    """The paper's distance on ``S^2 x R^3``: ``Psi(q1, q2) + |w1 - w2|`` (eq:dmet).

    ``q`` unit vectors, ``w`` body rates (rad/s); the sum mixes units as the paper does.
    :func:`pdav.model.equations.dmet` over JAX arrays (trailing axis 3).
    """
    from pdav.model.jax_tuples import vec

    return jax_backend().dmet(vec(q1), vec(w1), vec(q2), vec(w2))


def flow_field(la: LoopArrays, t: Array, R: Array, omega: Array) -> tuple[Array, Array]:
    """Closed-loop ``omega_dot`` and ``aux = [d_desired, d_saddle, Psi]`` at one state.

    ``d_desired``, ``d_saddle``: eq:dmet distances to ``(q_d, omega_d)`` and to the
    antipodal saddle ``(-q_d, -omega_d)``; ``Psi``: the pointing error eq:psi
    (:func:`pdav.model.equations.flow_distances`, the Numba engine's aux too).

    The signature is the one :func:`pdav.integrate.sample_flow` takes, so the batched
    engine and the single-trajectory path integrate exactly the same vector field.
    """
    import pdav._jax  # noqa: F401  (float64 before any JAX use)

    import jax.numpy as jnp

    from pdav.model.jax_tuples import flat_gains, flat_plant, flat_reference, from_vec, mat, vec

    jb = jax_backend()
    table, r_start = flat_reference(la.ref)
    Rt, wt = mat(R), vec(omega)
    r_d, q_d, q_d_dot, om_d, om_d_dot = jb.reference(t, table, r_start)
    wdot, psi, _, _ = jb.closed_loop_at(
        Rt,
        wt,
        flat_plant(la.plant),
        flat_plant(la.model),
        flat_gains(la.gains),
        r_d,
        q_d,
        q_d_dot,
        om_d,
        om_d_dot,
    )
    return from_vec(wdot), jnp.stack(jnp.broadcast_arrays(*jb.flow_distances(Rt, wt, q_d, om_d, psi)), -1)


def rotation_from_e3(q: np.ndarray) -> np.ndarray:
    """Rotations ``R`` (N, 3, 3) taking ``e3`` to unit vectors ``q`` (N, 3) by the shortest arc.

    ``R = exp(S(theta k))`` with ``k = e3 x q / |e3 x q|``, ``cos theta = q3``; at
    ``q = -e3`` the arc is the half turn about ``E1``.
    """
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    axis = np.stack([-q[:, 1], q[:, 0], np.zeros(len(q))], axis=1)  # e3 x q
    s = np.linalg.norm(axis, axis=1)
    theta = np.arctan2(s, q[:, 2])
    k = np.where(s[:, None] > 1e-300, axis / np.where(s > 1e-300, s, 1.0)[:, None], [1.0, 0.0, 0.0])
    return so3_array.expm_so3(k * theta[:, None])  # NumPy form of the one source: pdav.so3's numbers


def _reduce(carry, i, aux, tol):
    import jax.numpy as jnp

    first, last_out, dmin, imin, psi_max = carry
    d_des, d_anti, psi = aux[..., 0], aux[..., 1], aux[..., 2]
    inside = d_des < tol
    first = jnp.where((first < 0) & inside, i, first)
    last_out = jnp.where(inside, last_out, i)
    closer = d_anti < dmin
    return (
        first,
        last_out,
        jnp.where(closer, d_anti, dmin),
        jnp.where(closer, i, imin),
        jnp.maximum(psi_max, psi),
    )


def _batch_flow_chunk(
    la: LoopArrays,
    R0: Array,
    w0: Array,
    t0: Array,
    h: Array,
    tol: Array,
    n_steps: int,
    method: str = "rkmk4",
    unroll: int = 1,
):
    """Integrate one chunk ``R0`` (B, 3, 3), ``w0`` (B, 3) for ``n_steps`` steps of ``h``.

    Returns the raw reductions ``(R, w, first, last_out, d_min, i_min, psi_max, d_final)`` with
    step indices as integers (``-1`` for "never"); :func:`batch_flow` turns them into
    times. One compilation serves every chunk of the same shape.
    """
    import jax
    import jax.numpy as jnp

    stepper = _steppers()[method]
    f = partial(flow_field, la)

    def one(t, R, w):
        return stepper(f, t, R, w, h)

    step_all = jax.vmap(one, in_axes=(None, 0, 0))
    b = R0.shape[0]
    neg = jnp.full((b,), -1, dtype=jnp.int64)
    red0 = (neg, neg, jnp.full((b,), jnp.inf), neg, jnp.full((b,), -jnp.inf))

    def body(carry, _):
        i, R, w, red = carry
        t = t0 + i * h  # integer step counter: no rounding accumulates in t
        R1, w1, aux = step_all(t, R, w)  # aux at the step's start state
        return (i + 1, R1, w1, _reduce(red, i, aux, tol)), None

    init = (jnp.asarray(0, dtype=jnp.int64), R0, w0, red0)
    (i, R, w, red), _ = jax.lax.scan(body, init, None, length=n_steps, unroll=unroll)
    _, aux = jax.vmap(f, in_axes=(None, 0, 0))(t0 + i * h, R, w)
    first, last_out, dmin, imin, psi_max = _reduce(red, i, aux, tol)
    return R, w, first, last_out, dmin, imin, psi_max, aux[:, 0]


@functools.cache
def _jitted_chunk():
    from pdav._jax import jit  # float64 before any JAX use; pdav's XLA options

    f = jit(_batch_flow_chunk, static_argnames=("n_steps", "method", "unroll"))
    return functools.wraps(_batch_flow_chunk)(f)


def __getattr__(name: str) -> Any:
    """``batch_flow_chunk``: :func:`_batch_flow_chunk` under :func:`pdav._jax.jit`, and ``STEPPERS``
    (:data:`pdav.integrate.STEPPERS`): JAX is imported then."""
    if name == "batch_flow_chunk":
        return _jitted_chunk()
    if name == "STEPPERS":
        return _steppers()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _as_loop(model: Scenario | LoopArrays) -> LoopArrays:
    if isinstance(model, Scenario):
        from pdav.model.closed_loop import loop_arrays

        return loop_arrays(model)
    return model


def _check_states(R0: np.ndarray, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R0 = np.asarray(R0, dtype=np.float64)
    w0 = np.asarray(w0, dtype=np.float64)
    if R0.ndim != 3 or R0.shape[1:] != (3, 3):
        raise ParameterError("R0", R0.shape, "must have shape (N, 3, 3)")
    if w0.shape != (R0.shape[0], 3):
        raise ParameterError("omega0", w0.shape, f"must have shape ({R0.shape[0]}, 3)")
    if R0.shape[0] == 0:
        raise ParameterError("R0", R0.shape, "must hold at least one initial state")
    if not (np.all(np.isfinite(R0)) and np.all(np.isfinite(w0))):
        raise ParameterError("initial states", "non-finite", "every entry must be finite")
    ortho = np.abs(np.einsum("nji,njk->nik", R0, R0) - np.eye(3)).max()
    if ortho > 1e-9:
        raise ParameterError("R0", f"max |R^T R - I| = {ortho:.3g}", "must be rotations")
    return R0, w0


def _chunk_task(
    model, R0: np.ndarray, w0: np.ndarray, settings: FlowSettings, stop: Callable[[], bool] | None = None
) -> list[np.ndarray]:
    """One chunk, as a picklable task (runs here or on a Dask worker). ``stop`` (Numba
    engine): asked between slices of the horizon; true raises :class:`KeyboardInterrupt`."""
    if settings.resolved_engine == "numba":
        from pdav.integrate.compiled import batch_run, pack
        from pdav.model.arrays import pack_scenario

        s = settings
        out = batch_run(
            np.asarray(R0),
            np.asarray(w0),
            s.t0,
            s.step,
            s.tol,
            s.n_steps,
            pack_scenario(model) if isinstance(model, Scenario) else pack(model),
            integrator=s.method,
            stop=stop,
            lanes=s.lanes,
        )
        return [np.asarray(x) for x in out]
    import pdav._jax  # noqa: F401  (float64 before any JAX use)

    import jax.numpy as jnp

    args, kw = _chunk_arguments(_as_loop(model), jnp.asarray(R0), jnp.asarray(w0), settings)
    return [np.asarray(x) for x in _jitted_chunk()(*args, **kw)]


def _chunk_arguments(la, R0, w0, settings: FlowSettings) -> tuple[tuple, dict]:
    """The positional and static keyword arguments of the JAX engine's chunk (JAX arrays)."""
    import jax.numpy as jnp

    args = (la, R0, w0, jnp.asarray(settings.t0), jnp.asarray(settings.step), jnp.asarray(settings.tol))
    return args, {"n_steps": settings.n_steps, "method": settings.method, "unroll": settings.unroll}


def chunk_tasks(
    model: Scenario | LoopArrays, R0: np.ndarray, omega0: np.ndarray, settings: FlowSettings
) -> list[tuple[int, int, Callable[..., list[np.ndarray]]]]:
    """Split a batch into ``(start, stop, task)`` of at most ``settings.chunk_size`` states.

    JAX engine: chunks of ``chunk_size``, the last padded by repeating its last state, so
    every chunk has the same shape (one compilation). Numba engine: as many chunks, of
    sizes that differ by one at most and no padding (a compiled loop takes any length; with
    a chunk count that is a multiple of the threads, every thread gets the same work).
    Either way each trajectory's numbers do not depend on its chunk.
    """
    R0, omega0 = _check_states(R0, omega0)
    if not isinstance(model, Scenario):  # LoopArrays: plain NumPy travels to workers without a device
        import pdav._jax  # noqa: F401  (float64 before any JAX use)

        import jax

        model = jax.tree_util.tree_map(np.asarray, model)
    n, b = R0.shape[0], settings.chunk_size
    if settings.resolved_engine == "numba":
        edges = [n * k // -(-n // b) for k in range(-(-n // b) + 1)]  # ceil(n / b) near-equal chunks
        spans = [(lo, hi, np.arange(lo, hi)) for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    else:
        ends = [(lo, min(lo + b, n)) for lo in range(0, n, b)]
        spans = [(lo, hi, np.minimum(np.arange(lo, lo + b), hi - 1)) for lo, hi in ends]
    return [(lo, hi, partial(_chunk_task, model, R0[idx], omega0[idx], settings)) for lo, hi, idx in spans]


def batch_flow(
    model: Scenario | LoopArrays,
    R0: np.ndarray,
    omega0: np.ndarray,
    settings: FlowSettings = FlowSettings(),
    *,
    client: object | None = None,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Integrate ``N`` initial states of the closed loop and reduce each on the fly.

    Args:
        model: a :class:`~pdav.model.params.Scenario` (its plant, controller model, gains and
            reference are used; its integrator and initial state are not) or ready
            :class:`~pdav.model.closed_loop.LoopArrays`.
        R0: initial attitudes (N, 3, 3), body to inertial. omega0: body rates (N, 3), rad/s.
        settings: horizon, step, tolerances, chunk size, stepper.
        client: a ``distributed.Client`` to spread the chunks over (see
            :mod:`pdav.integrate.cluster`); ``None`` runs them here. Same numbers either way.
        threads: chunks run at once in this process when ``client`` is ``None``
            (default: one per CPU core).
        progress: called as ``progress(done, total)`` after each chunk.
    """
    import threading

    from pdav.integrate.cluster import run_tasks

    chunks = chunk_tasks(model, R0, omega0, settings)
    n = chunks[-1][1]
    parts: list[list[np.ndarray] | None] = [None] * len(chunks)
    done = 0
    if threads is None:
        threads = os.cpu_count() or 1
    # here, the chunks poll ``halt`` between slices of the horizon: an exception in this
    # thread (Ctrl-C, or one raised by ``progress``) ends them after their current slice
    halt = threading.Event()
    tasks = [task if client is not None else partial(task, stop=halt.is_set) for _, _, task in chunks]
    if client is None and settings.resolved_engine == "numba" and len(tasks) > 1:
        from pdav.integrate.compiled import load_kernels, pack
        from pdav.model.arrays import pack_scenario

        packed = pack_scenario(model) if isinstance(model, Scenario) else pack(model)
        load_kernels(packed, settings.t0, settings.method, lanes=settings.lanes)
    results = run_tasks(client, tasks, threads=threads, stop=halt)
    try:
        for k, raw in results:
            start, stop, _ = chunks[k]
            parts[k] = [x[: stop - start] for x in raw]
            done += stop - start
            if progress is not None:
                progress(done, n)
    finally:
        results.close()  # after an exception here (Ctrl-C in progress): stops the chunks
    return finish(*(np.concatenate(p) for p in zip(*parts, strict=True)), settings=settings)


def finish(R, w, first, last_out, dmin, imin, psi_max, d_final, *, settings: FlowSettings) -> BatchResult:
    """Turn raw step-index reductions of :func:`batch_flow_chunk` into a :class:`BatchResult`."""
    h, t0, n_steps = settings.step, settings.t0, settings.n_steps
    converged = np.asarray(d_final) < settings.tol
    t_reach = np.where(first >= 0, t0 + first * h, np.nan)
    t_settle = np.where(converged, t0 + (last_out + 1) * h, np.nan)
    return BatchResult(
        t_reach=t_reach,
        t_settle=t_settle,
        converged=converged,
        d_final=np.asarray(d_final),
        d_saddle_min=np.asarray(dmin),
        t_saddle_min=t0 + np.asarray(imin) * h,
        near_saddle=np.asarray(dmin) < settings.saddle_radius,
        psi_max=np.asarray(psi_max),
        R=np.asarray(R),
        omega=np.asarray(w),
        orthogonality=so3_array.orthogonality_error(np.asarray(R)),
        steps=int(len(converged)) * n_steps,
    )


def memory_per_trajectory(
    model: Scenario | LoopArrays, settings: FlowSettings = FlowSettings()
) -> dict[str, float]:
    """Bytes XLA allocates per trajectory for one chunk (arguments, outputs, temporaries).

    From the compiled chunk's ``memory_analysis()``; independent of the batch size and of
    the horizon, since nothing is stored per step. Returns ``{"bytes_per_trajectory",
    "chunk_bytes", "chunk_size"}``.
    """
    import pdav._jax  # noqa: F401  (float64 before any JAX use)

    import jax.numpy as jnp

    la = _as_loop(model)
    b = settings.chunk_size
    R0 = jnp.broadcast_to(jnp.eye(3), (b, 3, 3))
    w0 = jnp.zeros((b, 3))
    args, kw = _chunk_arguments(la, R0, w0, settings)
    compiled = _jitted_chunk().lower(*args, **kw).compile()
    m = compiled.memory_analysis()
    total = float(
        m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes
    )
    return {"bytes_per_trajectory": total / b, "chunk_bytes": total, "chunk_size": b}
