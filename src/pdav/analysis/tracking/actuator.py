"""Actuator demand: peak torque per axis and its frequency content over a grid of segment
durations and spins, simulated and predicted (:func:`pdav.model.mismatch.predict_torque`).

For each grid point the scenario's reference gets every segment lasting ``duration`` s and
the spin ``omega_d`` (the initial body rate is set to ``omega_d e3``, the paper's start at
equilibrium); the closed loop is simulated and the per-step maxima of ``|u_i|`` and ``|u|``
are taken (N m), with the strongest Hann-interpolated line of each torque component (Hz,
N m). The analytic peak of exact tracking is computed beside it. :func:`demand_dataset`
gives an xarray Dataset (NetCDF), :func:`demand_table` CSV rows; the PNG is drawn by
:func:`pdav.plots.actuator.demand_chart`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
import xarray as xr

from pdav.analysis.tracking.metrics import amplitude_spectrum, find_peaks
from pdav.analysis.tracking.torque_lines import predict_torque
from pdav.errors import ParameterError
from pdav.integrate.simulate import simulate
from pdav.model.params import Scenario

__all__ = [
    "with_spin_and_duration",
    "actuator_demand",
    "demand_table",
    "DEFAULT_DURATIONS",
    "DEFAULT_SPINS",
]

DEFAULT_DURATIONS = (0.5, 1.0, 2.0, 4.0)  # s
DEFAULT_SPINS = (600.0, 1000.0, 1400.0)  # rad/s


def with_spin_and_duration(
    sc: Scenario, spin: float | None = None, duration: float | None = None
) -> Scenario:
    """``sc`` with spin ``omega_d`` (rad/s; also the initial body rate ``omega_d e3``) and
    every segment lasting ``duration`` (s); ``None`` keeps the scenario's value."""
    ref = sc.reference
    initial = sc.initial
    if spin is not None:
        ref = dataclasses.replace(ref, spin=spin)
        initial = dataclasses.replace(initial, omega=(0.0, 0.0, float(ref.spin)))
    if duration is not None:
        ref = ref.with_segment_duration(duration)
    return dataclasses.replace(sc, reference=ref, initial=initial)


def _check_grid(name: str, values: Sequence[float]) -> np.ndarray:
    v = np.asarray(list(values), dtype=float)
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ParameterError(name, list(values), "must be a non-empty list of positive numbers")
    return v


def actuator_demand(
    sc: Scenario,
    durations: Sequence[float] = DEFAULT_DURATIONS,
    spins: Sequence[float] = DEFAULT_SPINS,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> xr.Dataset:
    """Simulated and predicted peak torque and dominant torque lines over ``durations x spins``."""
    d = _check_grid("durations", durations)
    w = _check_grid("spins", spins)
    shape = (len(d), len(w))
    peak = np.zeros(shape)
    peak_c = np.zeros(shape + (3,))
    pred = np.zeros(shape)
    pred_c = np.zeros(shape + (3,))
    line_hz = np.zeros(shape + (3,))
    line_amp = np.zeros(shape + (3,))
    res_hz = np.zeros(shape)
    total, done = d.size * w.size, 0
    for i, dur in enumerate(d):
        for j, spin in enumerate(w):
            s = with_spin_and_duration(sc, float(spin), float(dur))
            res = simulate(s, loop="continuous")
            m = res.step_max
            peak[i, j] = m[:, 5].max()
            peak_c[i, j] = m[:, 2:5].max(axis=0)
            p = predict_torque(s, res.t)
            pred[i, j], pred_c[i, j] = p.peak_torque, p.peak_components
            fs = s.integrator.sample_rate
            for k in range(3):
                f, a = amplitude_spectrum(res.u[:, k], fs)
                pk = find_peaks(f, a, n=1)
                line_hz[i, j, k] = pk[0].hz if pk else np.nan
                line_amp[i, j, k] = pk[0].amplitude if pk else np.nan
            res_hz[i, j] = fs / len(res.t)
            done += 1
            if progress is not None:
                progress(done, total)
    dims, dims3 = ("segment_duration", "spin"), ("segment_duration", "spin", "axis")

    def var(x, dd, units, name):
        return xr.Variable(dd, x, {"units": units, "long_name": name})

    return xr.Dataset(
        {
            "peak_torque": var(peak, dims, "N m", "simulated max |u| over every step"),
            "peak_torque_components": var(peak_c, dims3, "N m", "simulated max |u_i|"),
            "predicted_peak_torque": var(pred, dims, "N m", "analytic max |u| of exact tracking"),
            "predicted_peak_torque_components": var(pred_c, dims3, "N m", "analytic max |u_i|"),
            "line_hz": var(line_hz, dims3, "Hz", "strongest Hann-interpolated line of u_i"),
            "line_amplitude": var(line_amp, dims3, "N m", "its one-sided amplitude"),
            "resolution_hz": var(res_hz, dims, "Hz", "FFT bin width fs/N"),
        },
        coords={
            "segment_duration": ("segment_duration", d, {"units": "s"}),
            "spin": ("spin", w, {"units": "rad s-1"}),
            "axis": ("axis", ["1", "2", "3"]),
        },
        attrs={"window": "hann", "reference": sc.reference.kind},
    )


def demand_table(ds: xr.Dataset) -> str:
    """The grid as CSV text, one row per (segment_duration, spin)."""
    cols = ["segment_duration_s", "spin_rad_s", "peak_torque_Nm", "u1_peak_Nm", "u2_peak_Nm", "u3_peak_Nm",
            "predicted_peak_torque_Nm", "pred_u1_Nm", "pred_u2_Nm", "pred_u3_Nm",
            "u1_line_hz", "u2_line_hz", "u3_line_hz", "u1_line_Nm", "u2_line_Nm", "u3_line_Nm",
            "resolution_hz"]  # fmt: skip
    rows = [",".join(cols)]
    for i, dur in enumerate(ds.segment_duration.values):
        for j, spin in enumerate(ds.spin.values):
            vals = [dur, spin, float(ds.peak_torque[i, j])]
            vals += list(ds.peak_torque_components.values[i, j])
            vals += [float(ds.predicted_peak_torque[i, j])] + list(
                ds.predicted_peak_torque_components.values[i, j]
            )
            vals += list(ds.line_hz.values[i, j]) + list(ds.line_amplitude.values[i, j])
            vals += [float(ds.resolution_hz[i, j])]
            rows.append(",".join(f"{v:.9g}" for v in vals))
    return "\n".join(rows) + "\n"
