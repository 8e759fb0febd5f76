"""What ``pdav frequency`` computes for one scenario, as one result object.

:func:`frequency_report` runs (or reuses) the tracking simulation, measures every signal's
lines (:func:`pdav.analysis.linear.frequency.measure`), evaluates the paper's estimate eq:freqest
and its derivation, and compares the torque with the analytic torque lines
(:func:`pdav.analysis.tracking.torque_lines.compare_with_simulation`). The result is a
:class:`FrequencyReport`; its ``to_dict()`` is exactly the ``--json`` object.

Which line is searched for: the paper measured 318.6454 Hz at omega_d = 1000 rad/s
(:data:`pdav.analysis.linear.frequency.PAPER_FFT_HZ`); at any other spin that number says nothing,
so the line searched for is the one eq:freqest predicts for the scenario's spin.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pdav.analysis.linear.frequency import NutationEstimate
from pdav.analysis.tracking.metrics import Spectrum
from pdav.analysis.tracking.torque_lines import TorqueComparison
from pdav.model.params import Scenario

__all__ = ["FrequencyReport", "frequency_report", "MAIN_SIGNALS", "PAPER_SPIN"]

#: the signals the issue asks for, in its order; the extra ones follow them in the JSON
MAIN_SIGNALS = ("theta_dot", "phi_dot", "omega1", "omega2", "u1", "u2", "u3")
#: the spin (rad/s) at which the paper measured its FFT line
PAPER_SPIN = 1000.0


@dataclass(frozen=True)
class FrequencyReport:
    """eq:freqest against the measured lines of one tracking run (Hz, rad/s, N m)."""

    estimate: NutationEstimate
    derivation_vs_expm: Mapping[str, float]  # eq: step -> relative error against expm(A t)
    spectra: Mapping[str, Spectrum]  # MAIN_SIGNALS first, then the extra signals
    line_hz: float  # the line searched for in every spectrum
    line_source: str  # "paper FFT at 1000 rad/s" or "eq:freqest at this spin"
    line_by_signal: Mapping[str, Mapping[str, Any]]  # pdav.analysis.linear.frequency.paper_line_report
    torque: TorqueComparison
    controller_is_plant: bool
    duration: float  # s
    sample_rate: float  # Hz

    @property
    def paper_spin(self) -> bool:
        """Whether the run's spin is the paper's (its printed lines then apply)."""
        return self.estimate.omega_d == PAPER_SPIN

    def to_dict(self) -> dict[str, Any]:
        from pdav.analysis.linear.frequency import EULER_CONVENTION, PAPER_ESTIMATE_HZ, PAPER_FFT_HZ

        est = self.estimate
        cmp = self.torque
        return {
            "estimate_hz": {"nutation": est.nutation_hz, "precession": est.precession_hz},
            "estimate": {
                "formula": "eq:freqest f = (omega_d + mu_1)/(2 pi), frozen eq:mat at eq:des",
                "omega_d": est.omega_d,
                "lambda_1": est.lambda_1,
                "lambda_2": est.lambda_2,
                "mu_1": est.mu_1,
                "difference_tone_hz": est.difference_hz,
                "paper_estimate_hz": PAPER_ESTIMATE_HZ,
            },
            "derivation_vs_expm": dict(self.derivation_vs_expm),
            "euler_convention": EULER_CONVENTION,
            "measured": {n: s.to_dict() for n, s in self.spectra.items()},
            "paper_fft_line": {
                "hz": self.line_hz,
                "source": self.line_source,
                "paper_hz": PAPER_FFT_HZ,
                "by_signal": {k: dict(v) for k, v in self.line_by_signal.items()},
            },
            "comparison": {
                n: None
                if not s.peaks
                else {
                    "strongest_hz": s.peaks[0].hz,
                    "minus_estimate_hz": s.peaks[0].hz - est.nutation_hz,
                    "minus_paper_fft_hz": s.peaks[0].hz - PAPER_FFT_HZ if self.paper_spin else None,
                    "resolution_hz": s.resolution_hz,
                }
                for n, s in self.spectra.items()
            },
            "actuator": {
                "peak_torque": cmp.peak_torque_simulated,
                "peak_torque_components": list(cmp.peak_components_simulated),
                "predicted_peak_torque": cmp.peak_torque_predicted,
                "predicted_peak_torque_components": list(cmp.peak_components_predicted),
                "exact_tracking_peak_torque": cmp.exact_peak_torque,
                "exact_tracking_peak_torque_components": list(cmp.exact_peak_components),
            },
            "torque_lines": cmp.to_dict()["lines"],
            "tracking": cmp.to_dict()["tracking"],
            "controller_model": "the plant" if self.controller_is_plant else "mismatched (see scenario)",
            "duration": self.duration,
            "sample_rate": self.sample_rate,
        }

    def to_xarray(self):
        """Every measured spectrum (one variable per signal, its own frequency axis)."""
        import xarray as xr

        data = {}
        for n, s in self.spectra.items():
            da = s.to_xarray().rename({"frequency": f"frequency_{n}"})
            data[n] = da
        return xr.Dataset(data, attrs={"line_hz": self.line_hz, "line_source": self.line_source})


def frequency_report(
    sc: Scenario,
    progress: Callable[[float, float], None] | None = None,
    res=None,
) -> FrequencyReport:
    """Everything ``pdav frequency`` reports, for a resolved scenario.

    ``res``: the scenario's :class:`~pdav.integrate.simulate.SimulationResult` if the caller
    already has it (the report does), so the manoeuvre is not integrated twice.
    """
    from pdav.analysis.linear.frequency import (
        PAPER_FFT_HZ,
        derivation_errors,
        measure,
        nutation_estimate,
        paper_line_report,
    )
    from pdav.analysis.tracking.torque_lines import compare_with_simulation
    from pdav.integrate.simulate import simulate

    est = nutation_estimate(sc)
    if res is None:
        res = simulate(sc, progress=progress, loop="continuous")
    spec = measure(res)
    names = [n for n in MAIN_SIGNALS if n in spec] + [n for n in spec if n not in MAIN_SIGNALS]
    if est.omega_d == PAPER_SPIN:
        line, source = PAPER_FFT_HZ, "the paper's FFT line at omega_d = 1000 rad/s"
    else:
        line = est.nutation_hz
        source = f"eq:freqest at omega_d = {est.omega_d:g} rad/s"
    halfwidth = max(5.0, 5.0 * abs(est.omega_d) / PAPER_SPIN)  # the band scales with the lines
    return FrequencyReport(
        estimate=est,
        derivation_vs_expm=derivation_errors(est),
        spectra={n: spec[n] for n in names},
        line_hz=float(line),
        line_source=source,
        line_by_signal=paper_line_report(spec, line, halfwidth) if math.isfinite(line) else {},
        torque=compare_with_simulation(res),
        controller_is_plant=sc.controller_model is None,
        duration=res.duration,
        sample_rate=sc.integrator.sample_rate,
    )
