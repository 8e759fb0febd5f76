"""Parameter sweeps: a grid over gains, spin, segment duration and model mismatch.

A sweep is described by a SPEC.toml::

    scenario = "paper.toml"      # optional; relative to the spec file; default: the paper's
    analysis = "convergence"     # a name in ANALYSES: "convergence", "tracking", "exponents"
    chunk_points = 4             # grid points per stored chunk (the unit of resumption)

    [parameters]                 # the grid is the product of these lists
    "gains.Lambda" = [1e6, 25e6]
    "gains.gamma" = [250.0, 500.0]
    "reference.spin" = [500.0, 1000.0]
    "reference.segment_duration" = [1.0, 2.0]   # s, every segment
    "model.inertia_scale" = [0.9, 1.0, 1.1]     # controller's J = scale * true J

    [flow]                       # pdav.integrate.batch.FlowSettings: horizon, step, tol, ...
    horizon = 0.05

    [convergence]                # options of the analysis
    points = 64
    spins = [1000.0]
    keep_reference = false       # true: the scenario's segments instead of R_d = I held

    [tracking]                   # the tracking analysis takes one option
    horizon = 0.9                # s; default: the scenario's duration

Every table is checked when the spec is read (:data:`ANALYSIS_OPTIONS`): an unknown key or
option, or a value of the wrong type or range, is a :class:`pdav.ScenarioError` before any
grid point runs.

The convergence analysis holds the reference at ``R_d = I`` (:func:`pdav.analysis.flows.basin.basin_scenario`)
unless ``keep_reference = true``, so ``reference.segment_duration`` only matters with that
option or with ``analysis = "tracking"`` (the scenario's manoeuvre from its initial state).

Results: an :class:`xarray.Dataset` with one dimension per swept parameter (dots become
underscores: ``gains_Lambda``), saved as ``sweep.nc`` (NetCDF, h5netcdf) or ``sweep.zarr``.
Resumable: each finished chunk is written at once to ``OUT/chunks/chunk_NNNNN.nc``
(atomically) with the digest of the resolved spec and a SHA-256 of its values; a rerun
with the same spec and output folder loads the chunks that verify instead of recomputing
them, and recomputes (with one warning line) those that do not: truncated, empty, garbage,
edited, or a link. A chunk of another spec is refused, never mixed in.

Trajectories whose state stopped being finite are counted (``fraction_diverged``; the
convergence analysis) and a warning suggests a smaller step.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import math
import time
import warnings
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any, Literal, NamedTuple, TypeGuard

import numpy as np
import xarray as xr

from pdav.analysis.flows.basin import convergence_arrays, psi0_statistics
from pdav.errors import ParameterError, PdavError, ScenarioError
from pdav.errors import short_repr as _r
from pdav.integrate.batch import FlowSettings, batch_flow
from pdav.io.chunks import chunk_checksum, load_chunk, load_chunks
from pdav.io.output import claim_output, staged_output, write_netcdf
from pdav.io.scenario import load_scenario, scenario_digest
from pdav.model.params import Gains, Plant, Scenario

__all__ = [
    "SweepSpec",
    "SweepRun",
    "PARAMETERS",
    "ANALYSES",
    "ANALYSIS_OPTIONS",
    "load_sweep_spec",
    "parse_sweep_spec",
    "apply_parameters",
    "run_sweep",
]


def _set_gain(name: str, sc: Scenario, v: float) -> Scenario:
    return dataclasses.replace(sc, gains=dataclasses.replace(sc.gains, **{name: v}))


def _set_ref(name: Literal["spin", "hold"], sc: Scenario, v: float) -> Scenario:
    ref = sc.reference
    ref = dataclasses.replace(ref, spin=v) if name == "spin" else dataclasses.replace(ref, hold=v)
    return dataclasses.replace(sc, reference=ref)


def _segment_duration(sc: Scenario, v: float) -> Scenario:
    return dataclasses.replace(sc, reference=sc.reference.with_segment_duration(v))


def _model(sc: Scenario, **kw: Any) -> Plant:
    return dataclasses.replace(sc.controller_plant, **kw)


def _inertia_scale(sc: Scenario, v: float) -> Scenario:
    if not v > 0:
        raise ParameterError("model.inertia_scale", v, "must be positive")
    j = np.asarray(sc.plant.inertia) * v  # about the plant's point, so the model takes that point too
    model = _model(sc, inertia=tuple(map(tuple, j)), inertia_about=sc.plant.inertia_about)
    return dataclasses.replace(sc, controller_model=model)


def _mass_scale(sc: Scenario, v: float) -> Scenario:
    return dataclasses.replace(sc, controller_model=_model(sc, mass=sc.plant.mass * v))


#: Sweepable parameters: name -> ``f(scenario, value) -> scenario``.
PARAMETERS: dict[str, Callable[[Scenario, float], Scenario]] = {
    **{f"gains.{g.name}": partial(_set_gain, g.name) for g in dataclasses.fields(Gains)},
    "reference.spin": partial(_set_ref, "spin"),
    "reference.hold": partial(_set_ref, "hold"),
    "reference.segment_duration": _segment_duration,
    "model.inertia_scale": _inertia_scale,
    "model.mass_scale": _mass_scale,
}


def _convergence(sc: Scenario, opts: dict[str, Any], settings: FlowSettings) -> tuple[dict, int]:
    """A small convergence map per grid point, summarised (see :mod:`pdav.analysis.flows.basin`)."""
    keep = bool(opts.get("keep_reference", False))
    m = convergence_arrays(
        sc, int(opts.get("points", 64)), opts.get("spins"), settings, keep_reference=keep, warn=False
    )
    conv = m["converged"]
    ts = m["t_settle"][conv]
    rows = psi0_statistics(m, (0.0, 1.0, 2.0))
    out = {
        "fraction_converged": float(conv.mean()),
        "fraction_diverged": float(m["diverged"].mean()),
        "fraction_near_saddle": float(m["near_saddle"].mean()),
        "t_settle_median": float(np.median(ts)) if ts.size else math.nan,
        "t_settle_max": float(ts.max()) if ts.size else math.nan,
        "d_saddle_min": float(m["d_saddle_min"].min()),
        "psi_max": float(m["psi_max"].max()),
        "fraction_converged_psi0_below_1": rows[0]["fraction_converged"],
        "fraction_converged_psi0_above_1": rows[1]["fraction_converged"],
        "t_settle_median_psi0_below_1": rows[0]["t_settle_median"],
        "t_settle_median_psi0_above_1": rows[1]["t_settle_median"],
    }
    return out, int(m.attrs["steps"])


def _tracking(sc: Scenario, opts: dict[str, Any], settings: FlowSettings) -> tuple[dict, int]:
    """The scenario's own manoeuvre from its initial state: largest pointing error, end error."""
    import pdav._jax  # noqa: F401  (float64 before any JAX use)

    import jax.numpy as jnp

    from pdav import so3

    horizon = float(opts.get("horizon", sc.reference.duration))
    s = dataclasses.replace(settings, horizon=horizon, chunk_size=1)
    R0 = np.asarray(so3.expm_so3(jnp.asarray(sc.initial.rotation_vector)))[None]
    w = sc.initial.omega if sc.initial.omega is not None else (0.0, 0.0, sc.reference.spin)
    r = batch_flow(sc, R0, np.asarray(w, dtype=float)[None], s)
    return (
        {
            "psi_max": float(r.psi_max[0]),  # eq:psi; Psi_% = 50 Psi
            "d_final": float(r.d_final[0]),
            "converged": float(r.converged[0]),
            "orthogonality": float(r.orthogonality[0]),
        },
        r.steps,
    )


def _exponents(sc: Scenario, opts: dict[str, Any], settings: FlowSettings) -> tuple[dict, int]:
    """Frozen (the paper's eq:mat) and true (time-invariant body-frame) exponents at both
    equilibria (eq:des, eq:anti), from :mod:`pdav.analysis.linear.linearize` and
    :mod:`pdav.analysis.linear.floquet`.

    These linearize eq:cld, which depends on the gains and the spin only: the model
    mismatch parameters do not enter (use the convergence analysis for those).
    """
    from pdav.analysis.linear.floquet import true_linearization
    from pdav.analysis.linear.linearize import frozen_eigen
    from pdav.model.equilibria import equilibrium

    out: dict[str, float] = {}
    for which in ("desired", "antipodal"):
        eq = equilibrium(sc, which)
        fe = frozen_eigen(eq)
        tl = true_linearization(eq)
        out[f"{which}_frozen_max_re"] = float(np.max(np.real(fe.eigenvalues[fe.admissible])))
        out[f"{which}_true_max_re"] = float(np.max(np.real(tl.eigenvalues[tl.admissible])))
        out[f"{which}_true_n_unstable"] = float(tl.n_unstable)
    return out, 0


#: Analyses per grid point: name -> ``f(scenario, options, flow settings) -> (scalars, steps)``.
ANALYSES: dict[str, Callable[[Scenario, dict, FlowSettings], tuple[dict, int]]] = {
    "convergence": _convergence,
    "tracking": _tracking,
    "exponents": _exponents,
}


def _is_number(v: object) -> TypeGuard[float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _positive_int(v: object) -> str | None:
    ok = isinstance(v, int) and not isinstance(v, bool) and v >= 1
    return None if ok else "must be a positive integer"


def _finite_list(v: object) -> str | None:
    ok = isinstance(v, list) and v and all(_is_number(x) and math.isfinite(x) for x in v)
    return None if ok else "must be a non-empty list of finite numbers (rad/s)"


def _boolean(v: object) -> str | None:
    return None if isinstance(v, bool) else "must be true or false"


def _positive_time(v: object) -> str | None:
    ok = _is_number(v) and math.isfinite(v) and v > 0
    return None if ok else "must be a positive, finite time in s"


#: The options each analysis takes in its [table]: name -> check (an error text or ``None``).
ANALYSIS_OPTIONS: dict[str, dict[str, Callable[[object], str | None]]] = {
    "convergence": {"points": _positive_int, "spins": _finite_list, "keep_reference": _boolean},
    "tracking": {"horizon": _positive_time},
    "exponents": {},
}


def _check_options(name: str, opts: object, flow: FlowSettings) -> dict[str, Any]:
    """The [name] table of a spec, checked key by key (types, ranges, unknown keys)."""
    if not isinstance(opts, dict):
        raise ScenarioError(f"sweep spec: {name} = {_r(opts)} must be a table [{name}] of options")
    checks = ANALYSIS_OPTIONS[name]
    for key, value in opts.items():
        if key not in checks:
            known = ", ".join(checks) or "none"
            raise ScenarioError(f"sweep spec: [{name}] unknown option {_r(key)}; known options: {known}")
        rule = checks[key](value)
        if rule is not None:
            raise ScenarioError(f"sweep spec: [{name}] {key} = {_r(value)} {rule}")
    if name == "tracking" and "horizon" in opts:  # the run replaces the flow's horizon by it
        try:
            dataclasses.replace(flow, horizon=float(opts["horizon"]), chunk_size=1)
        except ParameterError as e:
            raise ScenarioError(f"sweep spec: [tracking] horizon: {e}") from None
    return opts


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A resolved sweep: base scenario, grid, analysis, flow settings, chunking."""

    base: Scenario
    parameters: tuple[tuple[str, tuple[float, ...]], ...]
    analysis: str = "convergence"
    options: tuple[tuple[str, Any], ...] = ()
    flow: FlowSettings = FlowSettings()
    chunk_points: int = 1
    format: str = "netcdf"

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for _, v in self.parameters)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape)) if self.parameters else 1

    def digest(self) -> str:
        """SHA-256 of everything that changes the numbers (chunks carry it)."""
        blob = json.dumps(
            {
                "base": scenario_digest(self.base),
                "parameters": self.parameters,
                "analysis": self.analysis,
                "options": self.options,
                "flow": dataclasses.asdict(self.flow),
                "chunk_points": self.chunk_points,
            },
            sort_keys=True,
            default=str,
        ).encode()
        return hashlib.sha256(blob).hexdigest()


def parse_sweep_spec(data: dict[str, Any], base_dir: Path | None = None) -> SweepSpec:
    """Build a :class:`SweepSpec` from a parsed SPEC.toml."""
    known = {"scenario", "analysis", "chunk_points", "format", "parameters", "flow", *ANALYSES}
    for key in data:
        if key not in known:
            raise ScenarioError(f"sweep spec: unknown key {_r(key)}; known: {', '.join(sorted(known))}")
    path = data.get("scenario")
    if path is not None and not isinstance(path, str):
        raise ScenarioError(f"sweep spec: scenario = {_r(path)} must be a path (a string)")
    if path is not None:
        p = Path(path)
        base = load_scenario(p if p.is_absolute() or base_dir is None else base_dir / p)
    else:
        base = load_scenario(None)
    analysis = data.get("analysis", "convergence")
    if not isinstance(analysis, str) or analysis not in ANALYSES:
        raise ScenarioError(f"sweep spec: analysis = {_r(analysis)}; known: {', '.join(ANALYSES)}")
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise ScenarioError("sweep spec: [parameters] must be a table of name = [values]")
    grid = []
    for name, values in params.items():
        if name not in PARAMETERS:
            sweepable = ", ".join(PARAMETERS)
            raise ScenarioError(f"sweep spec: unknown parameter {_r(name)}; sweepable: {sweepable}")
        if not (
            isinstance(values, list)
            and values
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        ):
            raise ScenarioError(f"sweep spec: {name} = {_r(values)} must be a non-empty list of numbers")
        grid.append((name, tuple(float(v) for v in values)))
    flow_tab = data.get("flow", {})
    if not isinstance(flow_tab, dict):
        raise ScenarioError(f"sweep spec: flow = {_r(flow_tab)} must be a table [flow] of FlowSettings keys")
    try:
        flow = FlowSettings(**flow_tab)
    except TypeError as e:
        fields = ", ".join(f.name for f in dataclasses.fields(FlowSettings))
        raise ScenarioError(f"sweep spec: [flow] {e}; known keys: {fields}") from None
    except ParameterError as e:
        raise ScenarioError(f"sweep spec: [flow] {e}") from None
    cp = data.get("chunk_points", 1)
    if not (isinstance(cp, int) and not isinstance(cp, bool) and cp >= 1):
        raise ScenarioError(f"sweep spec: chunk_points = {_r(cp)} must be a positive integer")
    fmt = data.get("format", "netcdf")
    if fmt not in ("netcdf", "zarr"):
        raise ScenarioError(f"sweep spec: format = {str(fmt)[:40]!r} must be 'netcdf' or 'zarr'")
    if fmt == "zarr" and importlib.util.find_spec("zarr") is None:  # before any chunk runs
        raise ScenarioError(
            "sweep spec: format = 'zarr' needs the zarr package (pip install zarr); or use 'netcdf'"
        )
    for name in ANALYSES:  # every options table given, not only the one that runs
        if name in data:
            _check_options(name, data[name], flow)
    opts = data.get(analysis, {})
    spec = SweepSpec(
        base=base,
        parameters=tuple(grid),
        analysis=analysis,
        options=tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in opts.items())),
        flow=flow,
        chunk_points=cp,
        format=fmt,
    )
    _check_size(spec)
    for i in range(spec.n_points):  # fail early on a bad value, not in the middle of a run
        apply_parameters(spec, i)
    return spec


def _check_size(spec: SweepSpec) -> None:
    """Refuse, before any work, a grid or per-point batch this machine cannot compute."""
    from pdav.analysis.flows.basin import check_batch_size
    from pdav.model.params import MAX_STEPS

    if spec.n_points > 10_000_000:
        raise ScenarioError(f"sweep spec: {spec.n_points:.3g} grid points; the limit is 1e7")
    opts = dict(spec.options)
    try:
        if spec.analysis == "convergence":
            spins = [abs(float(w)) for w in opts.get("spins", ())]
            spins += [abs(v) for n, vals in spec.parameters if n == "reference.spin" for v in vals]
            check_batch_size(int(opts.get("points", 64)) * max(1, len(opts.get("spins", ()))),
                             spec.flow, max([abs(spec.base.reference.spin), *spins]))  # fmt: skip
        elif spec.analysis == "tracking":
            horizon = float(opts.get("horizon", spec.base.reference.duration))
            steps = horizon / spec.flow.step
            if steps > MAX_STEPS:
                rule = f"gives {steps:.3g} steps; the limit is {MAX_STEPS:.0e}"
                raise ParameterError("[tracking] horizon", horizon, rule)
    except ParameterError as e:
        raise ScenarioError(f"sweep spec: {e}") from None


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read a SPEC.toml (see the module docstring)."""
    from pdav.io.scenario import parse_toml, read_input_text

    p = Path(path)
    return parse_sweep_spec(parse_toml(read_input_text(p, "sweep spec"), str(p)), p.parent)


def _grid_values(spec: SweepSpec, index: int) -> tuple[float, ...]:
    if not spec.parameters:
        return ()
    idx = np.unravel_index(index, spec.shape)
    return tuple(v[i] for (_, v), i in zip(spec.parameters, idx, strict=True))


def apply_parameters(spec: SweepSpec, index: int) -> Scenario:
    """The scenario at flat grid ``index`` (C order over ``spec.parameters``)."""
    sc = spec.base
    for (name, _), v in zip(spec.parameters, _grid_values(spec, index), strict=True):
        try:
            sc = PARAMETERS[name](sc, v)
        except PdavError as e:
            raise ScenarioError(f"sweep spec: {name} = {v}: {e}") from None
    return sc


def _sweep_chunk(spec: SweepSpec, indices: tuple[int, ...]) -> tuple[dict[str, list[float]], int]:
    """Run the analysis at the grid points ``indices`` (a picklable task)."""
    fn = ANALYSES[spec.analysis]
    opts = dict(spec.options)
    rows: dict[str, list[float]] = {}
    steps = 0
    for i in indices:
        out, n = fn(apply_parameters(spec, i), opts, spec.flow)
        steps += n
        for k, v in out.items():
            rows.setdefault(k, []).append(float(v))
    return rows, steps


class SweepRun(NamedTuple):
    """What :func:`run_sweep` did: the dataset, where it went, and what it cost."""

    dataset: xr.Dataset
    path: Path
    chunks: int
    computed_chunks: int
    reused_chunks: int
    steps: int
    wall_time: float


def _chunk_path(out: Path, k: int) -> Path:
    return out / "chunks" / f"chunk_{k:05d}.nc"


def _estimate_bytes(spec: SweepSpec, n_chunks: int) -> int:
    """Bytes the sweep writes, roughly: 16 results x 8 bytes per grid point, twice (chunks
    and the assembled file), plus about 40 kB of NetCDF headers per file."""
    return 2 * 16 * 8 * spec.n_points + 40_000 * (n_chunks + 2)


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    client: object | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SweepRun:
    """Run (or resume) a sweep into ``out``; return the assembled dataset and counters.

    Every chunk of ``spec.chunk_points`` grid points is one task (in this process or on
    the Dask ``client``); it is written to ``out/chunks`` as soon as it finishes, so an
    interrupted run loses at most the chunks in flight. ``progress(done, total)`` counts
    chunks (loaded ones included).
    """
    out = Path(out)
    t_start = time.perf_counter()
    digest = spec.digest()
    groups = [
        tuple(range(s, min(s + spec.chunk_points, spec.n_points)))
        for s in range(0, spec.n_points, spec.chunk_points)
    ]
    claim_output(out, estimate_bytes=_estimate_bytes(spec, len(groups)))  # checks, then the lock
    chunks_dir = out / "chunks"
    if chunks_dir.is_symlink() or (chunks_dir.exists() and not chunks_dir.is_dir()):
        raise PdavError(
            f"{str(chunks_dir)[:100]} is a link or not a folder: the sweep keeps its chunks there"
        )
    paths = [_chunk_path(out, k) for k in range(len(groups))]
    results: dict[int, xr.Dataset] = load_chunks(paths, lambda k, path: load_chunk(path, digest), "sweep")
    reused = len(results)
    pending = [k for k in range(len(groups)) if k not in results]
    if progress is not None:
        progress(reused, len(groups))
    from pdav.integrate.cluster import run_tasks

    computed_steps = 0
    tasks = [partial(_sweep_chunk, spec, groups[k]) for k in pending]
    for j, (rows, steps) in run_tasks(client, tasks):
        k = pending[j]
        ds = xr.Dataset(
            {name: (("index",), np.asarray(v, dtype=float)) for name, v in rows.items()},
            coords={"index": np.asarray(groups[k], dtype=np.int64)},
            attrs={"digest": digest, "steps": int(steps)},
        )
        ds.attrs["checksum"] = chunk_checksum(ds)
        write_netcdf(ds, _chunk_path(out, k))
        results[k] = ds
        computed_steps += steps
        if progress is not None:
            progress(len(results), len(groups))
    flat = xr.concat([results[k] for k in range(len(groups))], dim="index")
    total_steps = int(sum(int(results[k].attrs["steps"]) for k in results))
    ds = _assemble(spec, flat)
    ds.attrs.update(
        digest=digest,
        analysis=spec.analysis,
        steps=total_steps,
        base_scenario_digest=scenario_digest(spec.base),
    )
    if "fraction_diverged" in ds and np.nanmax(ds["fraction_diverged"].values) > 0:
        warnings.warn(
            f"sweep: trajectories diverged (state not finite) at "
            f"{int((ds['fraction_diverged'].values > 0).sum())} of {spec.n_points} grid points "
            f"(largest fraction {float(np.nanmax(ds['fraction_diverged'].values)):.3g}); "
            f"use a smaller [flow] step than {spec.flow.step:g} s",
            stacklevel=2,
        )
    name = "sweep.zarr" if spec.format == "zarr" else "sweep.nc"
    with staged_output(out, keep=("chunks",)) as stage:
        if spec.format == "zarr":
            try:
                ds.to_zarr(stage / name, mode="w")
            except ImportError as e:
                raise ScenarioError(f"format = 'zarr' needs the zarr package ({e}); use 'netcdf'") from None
        else:
            write_netcdf(ds, stage / name)
    return SweepRun(
        dataset=ds,
        path=out / name,
        chunks=len(groups),
        computed_chunks=len(pending),
        reused_chunks=reused,
        steps=computed_steps,
        wall_time=time.perf_counter() - t_start,
    )


def _assemble(spec: SweepSpec, flat: xr.Dataset) -> xr.Dataset:
    names = [n.replace(".", "_") for n, _ in spec.parameters]
    shape = spec.shape
    data = {}
    for var in flat.data_vars:
        v = flat[var].values[np.argsort(flat["index"].values)]
        data[var] = (tuple(names), v.reshape(shape)) if names else ((), v[0])
    coords = {n: (n, np.asarray(vals)) for n, (_, vals) in zip(names, spec.parameters, strict=True)}
    ds = xr.Dataset(data, coords=coords)
    for n, (orig, _) in zip(names, spec.parameters, strict=True):
        ds[n].attrs["parameter"] = orig
    return ds
