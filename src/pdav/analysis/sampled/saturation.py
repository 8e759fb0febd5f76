"""Saturation and sensor noise by simulation of the sampled loop (issue 14 item 4).

:func:`torque_margin`: the torque limit (N m, the same on every axis, or the scenario's
``torque_limit`` vector scaled) below which the scenario's manoeuvre fails, by bisection
on simulations of the sampled loop (:func:`pdav.integrate.sampled_loop.simulate_sampled`). A run
*fails* when the pointing error ``arccos(1 - Psi)`` exceeds ``tolerance_deg`` anywhere, or
the state stops being finite. The bisection assumes that a larger limit never fails where
a smaller one succeeds (saturation removes authority monotonically); the two runs that
bracket the answer are reported, so the assumption can be seen to hold there.

:func:`noise_effect`: the pointing error (max and RMS over the final hold, degrees) for a
list of gyro noise densities, same seed, everything else as in the scenario. With
``steady=True`` only the hold is simulated, from the desired equilibrium with the reference
held at ``R_d = I`` (:func:`pdav.analysis.flows.basin.basin_scenario`): the noise alone, without the
manoeuvre's transient, at a ninth of the cost for the paper's manoeuvre.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from pdav.errors import ParameterError
from pdav.integrate.sampled_loop import simulate_sampled
from pdav.model.implementation import Actuator, Implementation, Sensors
from pdav.model.params import Scenario

__all__ = ["TorqueMargin", "torque_margin", "NoiseEffect", "noise_effect", "pointing_error_deg"]


def pointing_error_deg(Psi: np.ndarray) -> np.ndarray:
    """Angle between ``q`` and ``q_d`` (deg) from ``Psi`` at the samples (a run's
    :attr:`~pdav.integrate.sampled_loop.SampledResult.Psi`, or a batch's row):
    ``arccos(1 - Psi)`` (eq:psi)."""
    with np.errstate(invalid="ignore"):
        return np.degrees(np.arccos(np.clip(1.0 - Psi, -1.0, 1.0)))


def _sampled(sc: Scenario, sample_rate: float | None) -> tuple[Scenario, Implementation]:
    """The scenario with the implementation it runs (``sample_rate`` Hz overrides its own), and that."""
    if sample_rate is not None:
        impl = Implementation(
            sample_rate=sample_rate, delay=0.0 if sc.implementation is None else sc.implementation.delay
        )
        return dataclasses.replace(sc, implementation=impl), impl
    if sc.implementation is None:
        raise ParameterError("sample_rate", None, "give one: the scenario has no [implementation] section")
    return sc, sc.implementation


def _per_axis(v: np.ndarray) -> tuple[float, float, float]:
    """A 3-vector (N m per axis) as a tuple of floats."""
    x, y, z = (float(c) for c in v)
    return x, y, z


def _with_limit(sc: Scenario, limit: tuple[float, float, float]) -> Scenario:
    act = sc.actuator if sc.actuator is not None else Actuator()
    return dataclasses.replace(sc, actuator=dataclasses.replace(act, torque_limit=limit))


@dataclass(frozen=True)
class TorqueMargin:
    """The torque limit the manoeuvre needs (N m), found by simulation.

    ``min_limit``: the smallest limit (per axis, N m) that succeeds, to ``rtol``;
    ``failing_limit``: the largest tried that fails; ``peak_torque``: the largest ``|u_i|``
    of the run without a limit (per axis); ``margin``: ``peak / min_limit`` on the axis
    that binds (how far the unsaturated demand may exceed the limit); ``max_error_deg`` of
    the succeeding and the failing bracket runs; ``tolerance_deg``; ``sample_rate_hz``.
    """

    min_limit: tuple[float, float, float]
    failing_limit: tuple[float, float, float]
    peak_torque: tuple[float, float, float]
    margin: float
    max_error_deg: float
    failing_error_deg: float
    unlimited_error_deg: float
    tolerance_deg: float
    sample_rate_hz: float
    runs: int

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def torque_margin(
    sc: Scenario,
    *,
    sample_rate: float | None = None,
    tolerance_deg: float = 1.0,
    rtol: float = 1e-3,
    steps_per_sample: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> TorqueMargin:
    """The torque limit below which the scenario's manoeuvre fails (see the module docstring).

    The limit's shape: the scenario's ``torque_limit`` if it has one (scaled), else equal on
    all three axes. ``sample_rate`` (Hz) overrides or supplies ``[implementation]``.
    """
    if not (math.isfinite(tolerance_deg) and 0.0 < tolerance_deg < 180.0):
        raise ParameterError("tolerance_deg", tolerance_deg, "must be between 0 and 180 degrees")
    sc, impl = _sampled(sc, sample_rate)
    shape = np.ones(3)
    if sc.actuator is not None and sc.actuator.torque_limit is not None:
        shape = np.asarray(sc.actuator.torque_limit) / max(sc.actuator.torque_limit)
    free = dataclasses.replace(
        sc, actuator=None if sc.actuator is None else dataclasses.replace(sc.actuator, torque_limit=None)
    )
    runs = 0

    def run(scale: float | None) -> float:
        nonlocal runs
        runs += 1
        s = free if scale is None else _with_limit(free, _per_axis(scale * shape))
        res = simulate_sampled(s, steps_per_sample=steps_per_sample)
        if progress is not None:
            progress(runs)
        err = pointing_error_deg(res.Psi)
        return math.inf if not np.all(np.isfinite(err)) else float(err.max())

    res0 = simulate_sampled(free, steps_per_sample=steps_per_sample)
    peak = np.abs(res0.torque).max(axis=0)
    e0 = float(pointing_error_deg(res0.Psi).max())
    if not e0 <= tolerance_deg:
        how = f"error {e0:.3g} deg" if math.isfinite(e0) else "the loop diverges"
        raise ParameterError(
            "tolerance_deg", tolerance_deg, f"the manoeuvre fails even without a limit ({how})"
        )
    hi = float(np.max(peak / shape)) * 1.001  # no axis saturates: the unlimited run
    e_hi = run(hi)
    lo = hi
    e_lo = e_hi
    while e_lo <= tolerance_deg:
        lo *= 0.5
        e_lo = run(lo)
        if lo < 1e-9 * hi:
            raise ParameterError("torque_limit", lo, "the manoeuvre succeeds at every limit tried")
        if e_lo <= tolerance_deg:
            hi, e_hi = lo, e_lo
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        e = run(mid)
        if e <= tolerance_deg:
            hi, e_hi = mid, e
        else:
            lo, e_lo = mid, e
    binding = int(np.argmax(peak / shape))
    return TorqueMargin(
        min_limit=_per_axis(hi * shape),
        failing_limit=_per_axis(lo * shape),
        peak_torque=_per_axis(peak),
        margin=float(peak[binding] / (hi * shape[binding])),
        max_error_deg=e_hi,
        failing_error_deg=e_lo,
        unlimited_error_deg=e0,
        tolerance_deg=float(tolerance_deg),
        sample_rate_hz=float(impl.sample_rate),
        runs=runs + 1,
    )


@dataclass(frozen=True)
class NoiseEffect:
    """Pointing error (deg) against gyro noise density (rad/s/sqrt(Hz)) over the final
    ``hold_s`` seconds of the manoeuvre: ``max_deg`` and ``rms_deg`` per density, and the
    Hann-windowed amplitude spectrum of ``Psi`` there (``psi_spectrum``, density x
    ``freq_hz``; :func:`pdav.analysis.tracking.metrics.amplitude_spectrum`)."""

    densities: np.ndarray
    max_deg: np.ndarray
    rms_deg: np.ndarray
    freq_hz: np.ndarray
    psi_spectrum: np.ndarray
    hold_s: float
    sample_rate_hz: float
    seed: int

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        del d["freq_hz"], d["psi_spectrum"]  # series: see to_xarray
        return d

    def to_xarray(self) -> xr.Dataset:
        return xr.Dataset(
            {
                "max_deg": (("density",), self.max_deg),
                "rms_deg": (("density",), self.rms_deg),
                "psi_spectrum": (("density", "freq_hz"), self.psi_spectrum),
            },
            coords={"density": self.densities, "freq_hz": self.freq_hz},
            attrs={"hold_s": self.hold_s, "sample_rate_hz": self.sample_rate_hz, "seed": self.seed},
        )


def noise_effect(
    sc: Scenario,
    densities: Sequence[float],
    *,
    sample_rate: float | None = None,
    steps_per_sample: int | None = None,
    steady: bool = False,
) -> NoiseEffect:
    """Run the manoeuvre once per gyro noise density (other sensor settings kept); with
    ``steady``, only a hold of ``sc.reference.hold`` s at the desired equilibrium."""
    d = np.asarray(list(densities), dtype=float)
    if d.ndim != 1 or d.size == 0 or not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise ParameterError("densities", list(densities), "must be a non-empty list of numbers >= 0")
    sc, impl = _sampled(sc, sample_rate)
    base = sc.sensors if sc.sensors is not None else Sensors()
    hold = sc.reference.hold
    if steady:
        from pdav.analysis.flows.basin import basin_scenario

        sc = basin_scenario(sc, hold)
        on_target = dataclasses.replace(
            sc.initial, rotation_vector=(0.0, 0.0, 0.0), omega=(0.0, 0.0, sc.reference.spin)
        )
        sc = dataclasses.replace(sc, initial=on_target)
    from pdav.analysis.tracking.metrics import amplitude_spectrum

    mx, rms, spec = np.zeros(d.size), np.zeros(d.size), []
    freq = np.zeros(0)
    for k, nd in enumerate(d):
        res = simulate_sampled(
            dataclasses.replace(sc, sensors=dataclasses.replace(base, gyro_noise_density=float(nd))),
            steps_per_sample=steps_per_sample,
        )
        last = res.t >= res.t[-1] - hold
        err = pointing_error_deg(res.Psi)[last]
        mx[k] = float(err.max())
        rms[k] = float(np.sqrt(np.mean(err**2)))
        freq, amp = amplitude_spectrum(res.Psi[last], impl.sample_rate)
        spec.append(amp)
    fs = float(impl.sample_rate)
    return NoiseEffect(d, mx, rms, freq, np.array(spec), float(hold), fs, int(base.seed))
