"""The basin under a torque limit: fraction of initial attitudes that converge against the limit
(issue 14 item 4).

:func:`torque_basin` starts the *sampled* loop (:mod:`pdav.integrate.sampled`, run by
:func:`pdav.integrate.sampled_batch.simulate_sampled_batch`) from the initial attitudes of the
continuous basin map (:mod:`pdav.analysis.flows.basin`: a Fibonacci lattice of pointing directions
``q(0)`` on ``S^2``, ``R(0)`` the shortest arc from ``e3``, ``omega(0) = spin_d e3``, the
reference held at ``R_d = I`` by :func:`pdav.analysis.flows.basin.basin_scenario`) once per torque
limit, and reports the fraction that converge.

Converged, as in the continuous map (:func:`pdav.analysis.flows.basin.convergence_map`): the eq:dmet
distance ``d = Psi + |omega - omega_d|`` to the desired state is below ``tol`` at the horizon,
here evaluated at the last recorded sample ``t_N = N T`` (``N = ceil(horizon / T)``; the run
ends on a sample). A run whose state stops being finite counts as not converged.

The loop: the scenario's ``[implementation]`` (rate and delay) and the lag and rate limit of
its ``[actuator]``, with the torque limit replaced by each limit tried; the sensors are ideal
(noise and bias off), so that the map isolates the torque limit
(:func:`pdav.analysis.sampled.saturation.noise_effect` covers the gyro). Without an
``[implementation]`` section the rate is :data:`RATE_FACTOR` times the critical
zero-order-hold rate (:func:`pdav.analysis.sampled.sampling.critical_sample_rate`), so the sampled
loop is well inside its stable range and the map shows the limit, not the rate.

What holds exactly, whatever the dynamics: a run whose unlimited commands stay within a limit
on every axis (``max_k |u_k,i| <= L_i``) is the unlimited run, sample for sample (the clip
returns its input unchanged, and a lag or rate limit keeps the torque between earlier
commands), so ``fraction_converged(L) >= fraction_unsaturated(L)``, the fraction of points
that converge without a limit and never ask for more than ``L``. Whether the fraction itself
falls monotonically as the limit shrinks is a property of the dynamics, not a theorem (a
saturated trajectory may happen to do better); the result reports what it finds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from pdav.analysis.flows.basin import basin_scenario, basin_states, desired_state, fibonacci_sphere
from pdav.errors import ParameterError
from pdav.model.implementation import Actuator, Implementation, lag_steps
from pdav.model.params import Scenario

__all__ = [
    "TorqueBasin",
    "torque_basin",
    "RATE_FACTOR",
    "limit_vectors",
    "auto_limits",
    "sampled_steps",
    "round_significant",
]

#: points run in one batch call: bounds the memory (every run's record, ~25 floats a
#: sample) to ~50 MB at the default horizon and rate
SLICE_POINTS = 256

#: without an ``[implementation]``, the sample rate is this many times the critical ZOH rate
RATE_FACTOR = 4.0


def limit_vectors(limits: Sequence[float | Sequence[float]]) -> np.ndarray:
    """``(K, 3)`` per-axis torque limits (N m) from scalars (the same on every axis) or
    3-vectors; ``inf`` (or a vector of them) means no limit. Refuses anything else."""
    out = []
    for lim in limits:
        v = (
            np.broadcast_to(np.asarray(lim, dtype=float), (3,))
            if np.ndim(lim) == 0
            else np.asarray(lim, float)
        )
        if v.shape != (3,) or np.any(np.isnan(v)) or np.any(v <= 0.0):
            raise ParameterError("torque limit", lim, "must be a positive number or three of them (N m)")
        out.append(v)
    if not out:
        raise ParameterError("torque limits", list(limits), "give at least one limit (N m)")
    return np.array(out)


#: RKMK4 steps per period keep ``h`` times the loop's fastest rate at this: RK4's relative
#: error per step is then about ``H_RATE^5 / 120 = 3e-9``, far below what a convergence test
#: to ``tol`` or a torque limit to 1 % needs
H_RATE = 0.05
#: ``h`` times the actuator lag's corner (rad/s): the closed-form lag the steps sample
H_LAG = 0.2


def sampled_steps(sc: Scenario, impl: Implementation) -> int:
    """RKMK4 steps per period of ``impl`` for simulations of ``sc``: ``h max_rate <= H_RATE``
    (:meth:`pdav.analysis.sampled.sampling.LoopPoint.max_rate`: spin, gains, gravity) and ``h w_b <=
    H_LAG`` with the scenario's lag, at least 4."""
    from pdav.analysis.sampled.sampling import loop_point

    pt = loop_point(sc, sample_rate=impl.sample_rate, delay=impl.delay)
    n = math.ceil(pt.period * pt.max_rate() / H_RATE)
    if pt.bandwidth_hz is not None:
        n = max(n, lag_steps(pt.sample_rate, pt.bandwidth_hz, H_LAG))
    return max(4, n)


def round_significant(x: float, digits: int, up: bool = False) -> float:
    """``x > 0`` rounded (``up``: up) to ``digits`` significant digits: a value a designer
    would pick, and one a command line can repeat exactly."""
    q = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    # through the decimal text, so that the value is exactly what its printed digits parse to
    return float(f"{(math.ceil(x / q - 1e-9) if up else round(x / q)) * q:.{digits}g}")


def auto_limits(peak: float, n: int, lowest: float | None = None) -> list[float]:
    """``n`` limits (N m) log-spaced from just above ``peak`` (1.01 times it, rounded up, so
    nothing saturates) down to ``lowest`` (default ``peak / 1000``), each rounded to 3
    significant digits so that a command line can repeat them exactly."""
    top = round_significant(1.01 * peak, 3, up=True)
    bottom = top / 1000.0 if lowest is None else min(float(lowest), top)
    return [round_significant(float(x), 3) for x in np.geomspace(top, bottom, n)]


@dataclass(frozen=True)
class TorqueBasin:
    """Fraction of initial attitudes converging under each torque limit (SI units).

    Attributes:
        limits: (K, 3) N m per body axis (``inf``: none), in the order given.
        points: (P, 3) initial pointing directions ``q(0)``; ``psi0``: (P,) eq:psi at t = 0.
        converged: (K, P) eq:dmet distance below ``tol`` at the last sample.
        d_final: (K, P) that distance (NaN where the state stopped being finite).
        converged_free, d_final_free: (P,) the same without a limit.
        peak_demand: (P, 3) N m, the largest ``|u_k,i|`` of each unlimited run.
        spin: rad/s (initial ``omega3`` and ``omega_d``); sample_rate_hz; rate_source
        (``"scenario"``, ``"given"`` or ``"4x critical"``); critical_rate_hz (Hz, when it was
        computed, else NaN); delay_s; horizon_s (``N T``); samples ``N``; tol;
        steps_per_sample (RKMK4 steps per period).
    """

    limits: np.ndarray
    points: np.ndarray
    psi0: np.ndarray
    converged: np.ndarray
    d_final: np.ndarray
    converged_free: np.ndarray
    d_final_free: np.ndarray
    peak_demand: np.ndarray
    spin: float
    sample_rate_hz: float
    rate_source: str
    critical_rate_hz: float
    delay_s: float
    horizon_s: float
    samples: int
    tol: float
    steps_per_sample: int

    @property
    def limit_scale(self) -> np.ndarray:
        """(K,) the largest per-axis limit of each row (N m): the figure's abscissa."""
        return self.limits.max(axis=1)

    @property
    def fraction_converged(self) -> np.ndarray:
        """(K,) fraction of the points that converge under each limit."""
        return self.converged.mean(axis=1)

    @property
    def fraction_free(self) -> float:
        """Fraction that converge without a limit."""
        return float(self.converged_free.mean())

    @property
    def unsaturated(self) -> np.ndarray:
        """(K, P) whether the unlimited run's commands stay within the limit on every axis."""
        return np.all(self.peak_demand[None, :, :] <= self.limits[:, None, :], axis=2)

    @property
    def fraction_unsaturated(self) -> np.ndarray:
        """(K,) the exact lower bound of :attr:`fraction_converged` (module docstring)."""
        return (self.unsaturated & self.converged_free[None, :]).mean(axis=1)

    @property
    def monotone(self) -> bool:
        """Whether the fraction never rises as the limit (its largest axis) shrinks."""
        order = np.argsort(-self.limit_scale, kind="stable")
        f = self.fraction_converged[order]
        return bool(np.all(np.diff(f) <= 0.0))

    def to_dict(self) -> dict:
        """Per-limit fractions and the settings (JSON-ready; per-point data: :meth:`to_xarray`)."""
        return {
            "limits_n_m": [[None if math.isinf(x) else float(x) for x in row] for row in self.limits],
            "fraction_converged": self.fraction_converged.tolist(),
            "fraction_unsaturated": self.fraction_unsaturated.tolist(),
            "fraction_converged_without_limit": self.fraction_free,
            "monotone": self.monotone,
            "points": int(self.points.shape[0]),
            "peak_demand_max_n_m": self.peak_demand.max(axis=0).tolist(),
            "peak_demand_median_n_m": np.median(self.peak_demand, axis=0).tolist(),
            "spin": self.spin,
            "sample_rate_hz": self.sample_rate_hz,
            "rate_source": self.rate_source,
            "critical_rate_hz": None if math.isnan(self.critical_rate_hz) else self.critical_rate_hz,
            "delay_s": self.delay_s,
            "horizon_s": self.horizon_s,
            "samples": self.samples,
            "tol": self.tol,
            "steps_per_sample": self.steps_per_sample,
            "criterion": "eq:dmet distance Psi + |omega - omega_d| below tol at the last sample",
        }

    def to_xarray(self) -> xr.Dataset:
        lim = ("limit",)
        return xr.Dataset(
            {
                "converged": (("limit", "point"), self.converged),
                "d_final": (("limit", "point"), self.d_final),
                "fraction_converged": (lim, self.fraction_converged),
                "fraction_unsaturated": (lim, self.fraction_unsaturated),
                "converged_free": (("point",), self.converged_free),
                "d_final_free": (("point",), self.d_final_free),
                "peak_demand": (("point", "axis"), self.peak_demand, {"units": "N m"}),
                "psi0": (("point",), self.psi0),
            },
            coords={
                "limit": np.arange(self.limits.shape[0]),
                "point": np.arange(self.points.shape[0]),
                "axis": ["x", "y", "z"],
                "torque_limit": (("limit", "axis"), self.limits, {"units": "N m"}),
                "x": ("point", self.points[:, 0]),
                "y": ("point", self.points[:, 1]),
                "z": ("point", self.points[:, 2]),
            },
            attrs={
                "spin": self.spin,
                "sample_rate_hz": self.sample_rate_hz,
                "rate_source": self.rate_source,
                "critical_rate_hz": self.critical_rate_hz,
                "delay_s": self.delay_s,
                "horizon_s": self.horizon_s,
                "samples": self.samples,
                "tol": self.tol,
                "steps_per_sample": self.steps_per_sample,
            },
        )


def _rate(sc: Scenario, sample_rate: float | None) -> tuple[Implementation, str, float]:
    """The implementation the map runs and where its rate came from (module docstring)."""
    if sample_rate is not None:
        delay = 0.0 if sc.implementation is None else sc.implementation.delay
        return Implementation(sample_rate=sample_rate, delay=delay), "given", math.nan
    if sc.implementation is not None:
        return sc.implementation, "scenario", math.nan
    from pdav.analysis.sampled.sampling import critical_sample_rate, loop_point

    crit = critical_sample_rate(loop_point(sc, sample_rate=1.0, delay=0.0))
    if not (math.isfinite(crit) and crit > 0.0):
        raise ParameterError("sample_rate", None, "give one: the loop has no critical rate to scale")
    return Implementation(sample_rate=RATE_FACTOR * crit), f"{RATE_FACTOR:g}x critical", float(crit)


def torque_basin(
    sc: Scenario,
    limits: Sequence[float | Sequence[float]] | None = None,
    n_points: int = 64,
    *,
    n_limits: int = 8,
    lowest: float | None = None,
    horizon: float = 0.5,
    tol: float = 1e-3,
    sample_rate: float | None = None,
    steps_per_sample: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> TorqueBasin:
    """The fraction of ``n_points`` initial attitudes that converge under each torque limit.

    ``limits``: N m, each a scalar (every axis) or a 3-vector, ``inf`` for none; ``None``:
    :func:`auto_limits` of the largest unlimited demand (``n_limits`` of them, down to
    ``lowest`` N m). The unlimited run is always made (it gives
    :attr:`TorqueBasin.peak_demand` and the exact lower bound). ``horizon`` (s) is rounded
    up to a whole number of samples; ``tol`` is the eq:dmet tolerance (dimensionless plus
    rad/s, as the paper mixes them);
    ``sample_rate`` (Hz) overrides the scenario's (see the module docstring for the
    default); ``steps_per_sample`` default :func:`sampled_steps`. ``progress(done, total)`` counts runs.
    """
    from scipy.spatial.transform import Rotation

    from pdav.integrate.sampled_batch import simulate_sampled_batch

    lim = None if limits is None else limit_vectors(limits)
    if limits is None and not (isinstance(n_limits, int) and n_limits >= 2):
        raise ParameterError("n_limits", n_limits, "must be an integer of at least 2")
    if lowest is not None and not (math.isfinite(lowest) and lowest > 0.0):
        raise ParameterError("lowest", lowest, "must be a positive torque (N m)")
    if not (math.isfinite(horizon) and horizon > 0.0):
        raise ParameterError("horizon", horizon, "must be positive and finite (s)")
    if not (math.isfinite(tol) and tol > 0.0):
        raise ParameterError("tol", tol, "must be positive and finite")
    impl, source, crit = _rate(sc, sample_rate)
    m = sampled_steps(sc, impl) if steps_per_sample is None else int(steps_per_sample)
    n = int(math.ceil(horizon * impl.sample_rate - 1e-9))
    t_end = n * impl.period
    points = fibonacci_sphere(n_points)  # the continuous map's lattice
    spin = float(sc.reference.spin)
    R0, w0 = basin_states(points, [spin])
    rotvec = Rotation.from_matrix(R0).as_rotvec()  # R(0) as the scenario's rotation vector
    base = dataclasses.replace(basin_scenario(sc, t_end), implementation=impl, sensors=None)
    act = sc.actuator if sc.actuator is not None else Actuator()
    q_d, om_d = desired_state(base, t_end)
    total = ((n_limits if lim is None else lim.shape[0]) + 1) * n_points

    def run(row: np.ndarray | None, k: int) -> tuple[np.ndarray, np.ndarray]:
        tl: tuple[float, float, float] | None = None
        if row is not None and not np.all(np.isinf(row)):
            x, y, z = (float(c) for c in np.minimum(row, 1e300))
            tl = (x, y, z)
        s = dataclasses.replace(base, actuator=dataclasses.replace(act, torque_limit=tl))
        scs = [
            dataclasses.replace(
                s, initial=dataclasses.replace(s.initial, rotation_vector=tuple(r), omega=tuple(w))
            )
            for r, w in zip(rotvec, w0, strict=True)
        ]
        ds, peaks = [], []
        # slices of points: a batch keeps every run's whole record, only its end is used here
        for j0 in range(0, n_points, SLICE_POINTS):
            part = scs[j0 : j0 + SLICE_POINTS]
            tick = None if progress is None else (lambda j, j0=j0: progress(k * n_points + j0 + j, total))
            b = simulate_sampled_batch(part, duration=t_end, steps_per_sample=m, progress=tick)
            q_end = b.q[:, -1, :]
            psi = 1.0 - q_end @ q_d  # eq:psi
            d = psi + np.linalg.norm(b.omega[:, -1, :] - om_d, axis=1)  # eq:dmet
            ds.append(np.where(np.isfinite(d), d, np.nan))
            peaks.append(np.abs(b.u).max(axis=1))
        return np.concatenate(ds), np.concatenate(peaks)

    d_free, peak = run(None, 0)
    if lim is None:
        lim = limit_vectors(auto_limits(float(np.nanmax(peak)), n_limits, lowest))
    d_all = np.empty((lim.shape[0], n_points))
    for k, row in enumerate(lim):
        d_all[k] = run(row, k + 1)[0]
    conv = np.nan_to_num(d_all, nan=np.inf) < tol
    return TorqueBasin(
        limits=lim,
        points=points,
        psi0=1.0 - points @ desired_state(base, 0.0)[0],  # eq:psi
        converged=conv,
        d_final=d_all,
        converged_free=np.nan_to_num(d_free, nan=np.inf) < tol,
        d_final_free=d_free,
        peak_demand=peak,
        spin=spin,
        sample_rate_hz=float(impl.sample_rate),
        rate_source=source,
        critical_rate_hz=crit,
        delay_s=float(impl.delay),
        horizon_s=float(t_end),
        samples=n,
        tol=float(tol),
        steps_per_sample=int(m),
    )
