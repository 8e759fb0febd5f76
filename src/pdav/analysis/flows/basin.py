"""Convergence maps over the sphere of pointing directions, and statistics against Psi(0).

The paper integrates ten trajectories near each equilibrium and concludes that the
controller "is better suited for high precision trajectory tracking, i.e. Psi(0) << 1"
(Sec. on the flow, after eq:deslocs). A map makes that quantitative: initial pointing
directions ``q(0)`` cover ``S^2`` evenly (a Fibonacci lattice), each starts at
``R(0)`` = the shortest-arc rotation taking ``e3`` to ``q(0)`` with ``omega(0) = spin e3``
for each spin of a set, and the reference is held at ``R_d = I``, ``omega_d = spin_d e3``
(eq:des, eq:anti: the setting of the paper's eigen-analysis) unless asked otherwise. For
every trajectory the batched engine (:mod:`pdav.integrate.batch`) reports the eq:dmet settling
time, the closest approach to the antipodal saddle and the largest pointing error on the
way; :func:`psi0_statistics` bins them by the initial error ``Psi(0) = 1 - q(0) . q_d``
(eq:psi).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from pdav.errors import ParameterError
from pdav.integrate.batch import FlowSettings, batch_flow, rotation_from_e3
from pdav.model.params import Reference, Scenario

if TYPE_CHECKING:  # xarray loads only when a Dataset is built (ConvergenceMap.to_xarray)
    import xarray as xr

__all__ = [
    "fibonacci_sphere",
    "check_batch_size",
    "basin_scenario",
    "basin_states",
    "desired_state",
    "convergence_map",
    "convergence_arrays",
    "ConvergenceMap",
    "psi0_statistics",
    "PSI0_EDGES",
]

#: Bin edges of Psi(0) for :func:`psi0_statistics`; Psi(0) = 1 is a 90 degree error.
PSI0_EDGES: tuple[float, ...] = (0.0, 0.01, 0.1, 0.5, 1.0, 1.5, 1.9, 2.0)


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` unit vectors (n, 3) spread evenly over ``S^2`` (the Fibonacci lattice).

    ``z_i = 1 - (2 i + 1) / n`` (equal-area bands) and azimuth ``i`` times the golden
    angle; each point stands for an area ``4 pi / n`` of the sphere.
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ParameterError("points", n, "must be a positive integer")
    from pdav.model.params import memory_limit_bytes

    need = 7 * 8 * int(n)  # the lattice and its temporaries, float64
    if need > memory_limit_bytes():  # refused before allocating (issue 27, item 13)
        raise ParameterError(
            "points",
            n,
            f"needs about {need / 2**30:.3g} GiB; the limit is {memory_limit_bytes() / 2**30:.3g} GiB",
        )
    i = np.arange(n, dtype=float)
    z = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))  # golden angle
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


#: Bytes per trajectory of a batch kept at once (initial and final states, reductions,
#: the lattice and the dataset built from them; measured about 0.6 kB, doubled for copies).
BYTES_PER_TRAJECTORY = 1200


def check_batch_size(trajectories: int, settings: FlowSettings, spin: float = 0.0) -> None:
    """Refuse a batch this machine cannot hold or a horizon of too many steps, before any
    allocation; warn when ``settings.step`` cannot resolve ``spin`` (rad/s)."""
    from pdav.model.params import MAX_STEPS, check_spin_step, memory_limit_bytes

    steps = settings.horizon / settings.step
    if steps > MAX_STEPS:
        raise ParameterError(
            "horizon",
            settings.horizon,
            f"gives {steps:.3g} steps of {settings.step:g} s per trajectory; the limit is {MAX_STEPS:.0e}",
        )
    need, limit = trajectories * BYTES_PER_TRAJECTORY, memory_limit_bytes()
    if need > limit:
        raise ParameterError(
            "trajectories",
            trajectories,
            f"need about {need / 2**30:.3g} GiB; the limit on this machine is {limit / 2**30:.3g} GiB "
            "(a quarter of its memory): use fewer points or spins",
        )
    check_spin_step(spin, settings.step, "--step")


def basin_scenario(sc: Scenario, horizon: float, keep_reference: bool = False) -> Scenario:
    """The scenario with its reference held at ``R_d = I`` for ``horizon`` seconds.

    Keeps the plant, controller model, gains, reference kind and spin ``spin_d``; drops
    the pointing segments (``keep_reference=True`` keeps the scenario's own reference).
    """
    if keep_reference:
        return sc
    ref = Reference(kind=sc.reference.kind, spin=sc.reference.spin, hold=horizon, segments=())
    return dataclasses.replace(sc, reference=ref)


def basin_states(points: np.ndarray, spins: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Initial states for every (point, spin) pair, point-major: ``R0`` (P*S, 3, 3), ``w0``.

    ``R0`` takes ``e3`` to the point by the shortest arc, ``w0 = spin e3`` (body, rad/s).
    """
    s = np.asarray(spins, dtype=float).reshape(-1)
    if s.size == 0 or not np.all(np.isfinite(s)):
        raise ParameterError("spins", s.tolist(), "must be one or more finite numbers (rad/s)")
    R = rotation_from_e3(points)
    R0 = np.repeat(R, s.size, axis=0)
    w0 = np.zeros((R0.shape[0], 3))
    w0[:, 2] = np.tile(s, len(points))
    return R0, w0


@dataclasses.dataclass(frozen=True, eq=False)  # eq=False: its arrays have no truth value
class ConvergenceMap:
    """A convergence map as NumPy arrays: what :func:`convergence_map` returns as a Dataset.

    ``m[name]`` gives an array: the per-trajectory results ``(point, spin)`` (``t_reach``,
    ``t_settle`` in s, ``converged``, ``diverged``, ``d_final``, ``d_saddle_min``,
    ``t_saddle_min`` in s, ``near_saddle``, ``psi_max``, ``orthogonality``), ``psi0``
    ``(point,)``, the lattice ``x``, ``y``, ``z`` and ``spin`` (rad/s). Summaries (the CLI's
    JSON) need no xarray; :meth:`to_xarray` builds the Dataset when one is wanted.
    """

    directions: np.ndarray  # (point, 3) unit vectors q(0)
    spins: np.ndarray  # (spin,) rad/s
    psi0: np.ndarray  # (point,) eq:psi at t = 0
    results: Mapping[str, np.ndarray]  # name -> (point, spin)
    attrs: Mapping[str, Any]

    def __getitem__(self, name: str) -> np.ndarray:
        coords = {"spin": self.spins, "psi0": self.psi0, "point": np.arange(len(self.directions))}
        coords.update(x=self.directions[:, 0], y=self.directions[:, 1], z=self.directions[:, 2])
        if name in coords:
            return coords[name]
        return self.results[name]

    def to_dict(self) -> dict[str, Any]:
        return {
            "attrs": dict(self.attrs),
            "spins": self.spins.tolist(),
            "psi0": self.psi0.tolist(),
            "directions": self.directions.tolist(),
            **{k: v.tolist() for k, v in self.results.items()},
        }

    def to_xarray(self) -> xr.Dataset:
        """The :class:`xarray.Dataset` with dimensions ``point`` and ``spin``."""
        import xarray as xr

        dims = ("point", "spin")
        units = {"t_reach": "s", "t_settle": "s", "t_saddle_min": "s"}
        # xarray variables: (dims, values) or (dims, values, attrs)
        data: dict[
            str, tuple[tuple[str, ...], np.ndarray] | tuple[tuple[str, ...], np.ndarray, dict[str, str]]
        ] = {"psi0": (("point",), self.psi0)}
        for name, v in self.results.items():
            data[name] = (dims, v, {"units": units[name]}) if name in units else (dims, v)
        return xr.Dataset(
            data,
            coords={
                "point": np.arange(len(self.directions)),
                "spin": ("spin", self.spins, {"units": "rad/s"}),
                "x": ("point", self.directions[:, 0]),
                "y": ("point", self.directions[:, 1]),
                "z": ("point", self.directions[:, 2]),
            },
            attrs=dict(self.attrs),
        )


def desired_state(sc: Scenario, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(q_d, omega_d)`` of the scenario's reference at ``t`` s (eq:des; rad/s), from the
    one model source in NumPy: the maps' paths import no JAX."""
    from pdav.model.arrays import pack_reference
    from pdav.model.backends import numpy_backend
    from pdav.model.reference import reference_arrays

    table, r_start = pack_reference(reference_arrays(sc.reference, xp=np))
    state = numpy_backend().reference(float(t), table, r_start)
    return np.asarray(state[1], dtype=float), np.asarray(state[3], dtype=float)


def convergence_map(
    sc: Scenario,
    n_points: int,
    spins: Sequence[float] | None = None,
    settings: FlowSettings = FlowSettings(),
    *,
    keep_reference: bool = False,
    client: object | None = None,
    progress: Callable[[int, int], None] | None = None,
    warn: bool = True,
) -> xr.Dataset:
    """Integrate the closed loop from a Fibonacci lattice of ``n_points`` directions x spins.

    Returns an :class:`xarray.Dataset` with dimensions ``point`` and ``spin``: the lattice
    coordinates ``x, y, z``, ``psi0`` (eq:psi at t = 0) and every reduction of
    :class:`pdav.integrate.batch.BatchResult`; attributes hold the settings and ``steps`` (all
    integration steps). ``spins`` default to ``[spin_d]`` (rad/s). The options are those of
    :func:`convergence_arrays`, which gives the same map as NumPy arrays.
    """
    m = convergence_arrays(
        sc, n_points, spins, settings,
        keep_reference=keep_reference, client=client, progress=progress, warn=False,
    )  # fmt: skip
    if warn:
        _warn_diverged(m)
    return m.to_xarray()


def convergence_arrays(
    sc: Scenario,
    n_points: int,
    spins: Sequence[float] | None = None,
    settings: FlowSettings = FlowSettings(),
    *,
    keep_reference: bool = False,
    client: object | None = None,
    progress: Callable[[int, int], None] | None = None,
    warn: bool = True,
) -> ConvergenceMap:
    """:func:`convergence_map` as a :class:`ConvergenceMap` of NumPy arrays (no xarray).

    ``keep_reference``: the scenario's reference instead of holding ``R_d = I``; ``client``:
    a ``distributed.Client`` for the chunks (``None``: threads here); ``progress(done,
    total)`` after each chunk. ``diverged`` marks trajectories whose final state is not
    finite (the fixed step was too large for them); they count as not converged, their
    fraction is the attribute ``fraction_diverged``, and with ``warn`` a warning suggests a
    smaller step.
    """
    spins = [sc.reference.spin] if spins is None else list(spins)
    check_batch_size(n_points * len(spins), settings, max(abs(w) for w in [*spins, sc.reference.spin]))
    points = fibonacci_sphere(n_points)
    bsc = basin_scenario(sc, settings.t0 + settings.horizon, keep_reference)
    R0, w0 = basin_states(points, spins)
    res = batch_flow(bsc, R0, w0, settings, client=client, progress=progress)
    q_d0 = desired_state(bsc, settings.t0)[0]
    shape = (n_points, len(spins))
    diverged = ~(
        np.isfinite(res.d_final) & np.isfinite(res.R).all(axis=(1, 2)) & np.isfinite(res.omega).all(axis=1)
    )
    results = {
        "t_reach": res.t_reach,
        "t_settle": res.t_settle,
        "converged": res.converged & ~diverged,
        "diverged": diverged,
        "d_final": res.d_final,
        "d_saddle_min": res.d_saddle_min,
        "t_saddle_min": res.t_saddle_min,
        "near_saddle": res.near_saddle,
        "psi_max": res.psi_max,
        "orthogonality": res.orthogonality,
    }
    m = ConvergenceMap(
        directions=points,
        spins=np.asarray(spins, dtype=float),
        psi0=1.0 - points @ q_d0,  # eq:psi
        results={k: np.asarray(v).reshape(shape) for k, v in results.items()},
        attrs={
            "horizon_s": settings.n_steps * settings.step,
            "step_s": settings.step,
            "tol": settings.tol,
            "saddle_radius": settings.saddle_radius,
            "method": settings.method,
            "spin_d": sc.reference.spin,
            "steps": res.steps,
            "fraction_diverged": float(diverged.mean()),
            "reference": "scenario" if keep_reference else "held at R_d = I",
        },
    )
    if warn:
        _warn_diverged(m)
    return m


def _warn_diverged(m: ConvergenceMap) -> None:
    """Warn when trajectories of the map diverged (their state is not finite), suggesting a
    smaller step; the warning names the line that called the caller (a public function)."""
    diverged = m["diverged"]
    if diverged.any():
        warnings.warn(
            f"{int(diverged.sum())} of {diverged.size} trajectories diverged (state not finite) "
            f"with step {m.attrs['step_s']:g} s: use a smaller --step",
            stacklevel=3,
        )


def psi0_statistics(ds: xr.Dataset | ConvergenceMap, edges: Sequence[float] = PSI0_EDGES) -> list[dict]:
    """Per bin of ``Psi(0)``: count, fractions converged / near the saddle, settling times,
    over a map (the Dataset of :func:`convergence_map` or a :class:`ConvergenceMap`).

    Each row: ``psi0_lo``, ``psi0_hi``, ``trajectories``, ``fraction_converged``,
    ``fraction_near_saddle``, ``fraction_overshoot`` (``psi_max`` exceeded ``Psi(0)`` by
    more than 1e-9: the pointing error first grew), ``t_settle_median``, ``t_settle_p90``
    (s, over converged trajectories), ``d_saddle_min_median``, ``psi_max_median``.
    """
    ts = np.asarray(ds["t_settle"])
    psi0 = np.broadcast_to(np.asarray(ds["psi0"])[:, None], ts.shape).ravel()
    ts = ts.ravel()
    conv = np.asarray(ds["converged"]).ravel()
    near = np.asarray(ds["near_saddle"]).ravel()
    dsad = np.asarray(ds["d_saddle_min"]).ravel()
    pmax = np.asarray(ds["psi_max"]).ravel()
    rows = []
    e = np.asarray(edges, dtype=float)
    for k in range(len(e) - 1):
        last = k == len(e) - 2
        sel = (psi0 >= e[k]) & ((psi0 <= e[k + 1]) if last else (psi0 < e[k + 1]))
        n = int(sel.sum())
        tsc = ts[sel & conv]
        rows.append(
            {
                "psi0_lo": float(e[k]),
                "psi0_hi": float(e[k + 1]),
                "trajectories": n,
                "fraction_converged": float(conv[sel].mean()) if n else math.nan,
                "fraction_near_saddle": float(near[sel].mean()) if n else math.nan,
                "fraction_overshoot": float((pmax[sel] > psi0[sel] + 1e-9).mean()) if n else math.nan,
                "t_settle_median": float(np.median(tsc)) if tsc.size else math.nan,
                "t_settle_p90": float(np.quantile(tsc, 0.9)) if tsc.size else math.nan,
                "d_saddle_min_median": float(np.median(dsad[sel])) if n else math.nan,
                "psi_max_median": float(np.median(pmax[sel])) if n else math.nan,
            }
        )
    return rows
