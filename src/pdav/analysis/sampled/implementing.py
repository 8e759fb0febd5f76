"""The numbers of the report's "Implementing PDAV" section, in one result (issue 14 item 5).

:func:`implementing_pdav` gathers: the critical zero-order-hold rate against the spin
(:func:`pdav.analysis.sampled.sampling.sampling_sweep`, each boundary confirmed by simulation), the
analysis at the scenario's spin, and at one hardware rate (the scenario's
``[implementation]`` rate, else twice the critical rate): the delay margin with an ideal
actuator, the lowest actuator lag bandwidth without delay, the torque limit below which the
scenario's manoeuvre fails (:func:`pdav.analysis.sampled.saturation.torque_margin`), the basin under
a torque limit (:func:`pdav.analysis.flows.torque_basin.torque_basin`) and the pointing error
against the gyro noise (:func:`pdav.analysis.sampled.saturation.noise_effect`, steady hold).

Chosen for cost (the section is part of ``pdav reproduce``): three spins from a quarter of
the scenario's to 1.75 times it, evenly spaced so that the scenario's is one of them and
``pdav sampling --omega-d`` draws the same sweep (:func:`sweep_spins`, :func:`sweep_option`);
the margins are bisected to :data:`RTOL`; the simulations take
:func:`pdav.analysis.flows.torque_basin.sampled_steps` RKMK4 steps per period (``h`` times the
loop's fastest rate 0.05: RK4's relative error per step about 3e-9).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pdav.analysis.flows.torque_basin import TorqueBasin, round_significant, sampled_steps, torque_basin
from pdav.analysis.sampled.sampling import (
    SamplingResult,
    SamplingSweep,
    loop_point,
    max_delay,
    min_actuator_bandwidth,
    sampling_analysis,
    sampling_sweep,
)
from pdav.analysis.sampled.saturation import NoiseEffect, TorqueMargin, noise_effect, torque_margin
from pdav.errors import ParameterError
from pdav.model.implementation import Implementation
from pdav.model.params import Scenario
from pdav.model.time_scales import time_scale

__all__ = [
    "ImplementingPdav",
    "implementing_pdav",
    "SWEEP",
    "sweep_option",
    "NOISE_DENSITIES",
    "round_up",
    "sweep_spins",
    "STEPS",
]

#: the sweep: ``(start, stop, n)``, start and stop as multiples of the scenario's spin
#: (evenly spaced: 0.25, 1 and 1.75 times it; each spin costs seconds)
SWEEP = (0.25, 1.75, 3)
#: gyro noise densities (rad/s/sqrt(Hz)): none, a good MEMS gyro, ten and a hundred times it
NOISE_DENSITIES = (0.0, 1e-4, 1e-3, 1e-2)
#: relative tolerance of the delay, bandwidth and torque bisections
RTOL = 1e-2
#: initial attitudes of the torque-limited basin, torque limits tried, and its horizon (s)
BASIN_POINTS = 24
BASIN_LIMITS = 8
BASIN_HORIZON = 0.25  # s for the paper's gains; scaled to the loop's slowest rate (issue 25)
#: the sub-steps :func:`implementing_pdav` announces through ``progress``, in order
STEPS = (
    "critical rate against the spin",
    "analysis at the scenario's rate",
    "delay margin and actuator bandwidth",
    "torque margin of the manoeuvre",
    "basin under a torque limit",
    "gyro noise",
)


def round_up(x: float, digits: int) -> float:
    """``x > 0`` rounded up to ``digits`` significant digits (a rate a designer would pick,
    and one a command line can repeat exactly)."""
    return round_significant(x, digits, up=True)


def sweep_option(sc: Scenario) -> str:
    """The ``--omega-d START:STOP:N`` text of :data:`SWEEP` for this scenario (rad/s)."""
    w = float(sc.reference.spin)
    return f"{SWEEP[0] * w:.12g}:{SWEEP[1] * w:.12g}:{SWEEP[2]}"


def sweep_spins(sc: Scenario) -> list[float]:
    """The spins of :func:`sweep_option` (rad/s), evenly spaced as ``pdav sampling`` spaces
    them, with the entry nearest the scenario's spin set to it exactly."""
    w = float(sc.reference.spin)
    start, stop, n = (float(x) for x in sweep_option(sc).split(":"))
    spins = np.linspace(start, stop, int(n))
    spins[int(np.argmin(np.abs(spins - w)))] = w
    return spins.tolist()


@dataclass(frozen=True)
class ImplementingPdav:
    """``sweep`` (critical rate against spin), ``at_spin`` (the scenario's spin), and at
    ``sample_rate_hz`` (``rate_source``: "scenario" or "2x critical"): ``max_delay_s``
    (ideal actuator), ``min_actuator_bandwidth_hz`` (no delay), ``torque`` (the torque
    margin of the manoeuvre; ``None`` when it cannot be found, ``torque_error`` says why),
    ``basin`` (fraction converged against the torque limit), ``noise`` (pointing error
    against the gyro noise, steady hold); ``steps_per_sample`` of those simulations;
    ``rtol`` of the bisections. ``basin`` and ``noise`` are ``None`` where the loop with the
    scenario's hardware is unstable at that rate (``skipped`` says so in words): every
    path would diverge, and no number would describe it (issue 27, item 2)."""

    sweep: SamplingSweep
    at_spin: SamplingResult
    sample_rate_hz: float
    rate_source: str
    max_delay_s: float
    min_actuator_bandwidth_hz: float
    torque: TorqueMargin | None
    basin: TorqueBasin | None
    noise: NoiseEffect | None
    steps_per_sample: int
    rtol: float
    torque_error: str = ""
    skipped: str = ""

    def to_dict(self) -> dict:
        return {
            "sweep": self.sweep.to_dict(),
            "at_spin": self.at_spin.to_dict(),
            "sample_rate_hz": self.sample_rate_hz,
            "rate_source": self.rate_source,
            "max_delay_s": self.max_delay_s,
            "min_actuator_bandwidth_hz": self.min_actuator_bandwidth_hz,
            "torque": None if self.torque is None else self.torque.to_dict(),
            "torque_error": self.torque_error,
            "torque_basin": None if self.basin is None else self.basin.to_dict(),
            "noise": None if self.noise is None else self.noise.to_dict(),
            "skipped": self.skipped,
            "steps_per_sample": self.steps_per_sample,
            "rtol": self.rtol,
        }


def _from_sweep(sc: Scenario, sw: SamplingSweep) -> SamplingResult:
    """The sweep's entry at the scenario's spin as a :class:`SamplingResult` (no
    ``[implementation]``: nothing at a rate to add, so nothing is computed twice)."""
    from pdav.model.implementation import implementation_warnings

    k = int(np.argmin(np.abs(sw.spins - sc.reference.spin)))
    below, above = sw.confirmed_below, sw.confirmed_above  # both None, or both arrays
    conf = (None, None) if below is None or above is None else (bool(below[k]), bool(above[k]))
    return SamplingResult(
        spin=float(sw.spins[k]),
        critical_sample_rate_hz=float(sw.critical_hz[k]),
        critical_zoh_hz=float(sw.critical_zoh_hz[k]),
        critical_frozen_zoh_hz=float(sw.critical_frozen_zoh_hz[k]),
        delay_s=sw.delay_s,
        bandwidth_hz=sw.bandwidth_hz,
        sample_rate_hz=None,
        spectral_radius=None,
        stable=None,
        fd_rel_error=None,
        zoh_rel_error=None,
        fixed_point_residual=None,
        max_delay_s=None,
        min_actuator_bandwidth_hz=None,
        continuous_exponents=sw.continuous_exponents,
        nutation_hz=float(sw.nutation_hz[k]),
        confirmed_below=conf[0],
        confirmed_above=conf[1],
        warnings=tuple(implementation_warnings(sc)),
    )


def implementing_pdav(
    sc: Scenario,
    spins: Sequence[float] | None = None,
    *,
    sample_rate: float | None = None,
    noise_densities: Sequence[float] = NOISE_DENSITIES,
    basin_points: int = BASIN_POINTS,
    progress: Callable[[str], None] | None = None,
) -> ImplementingPdav:
    """Everything the "Implementing PDAV" section reports (see the module docstring).

    ``spins`` (rad/s): default :func:`sweep_spins`. The hardware rate: ``sample_rate`` (Hz),
    else the scenario's, else twice the critical rate at the scenario's spin rounded up to
    4 significant digits. The torque
    basin's limits run from above its largest demand down to half the manoeuvre's smallest
    surviving limit, so the manoeuvre's numbers fall inside the figure.
    """

    def say(what: str) -> None:
        if progress is not None:
            progress(what)

    w = sweep_spins(sc) if spins is None else sorted(set(spins) | {float(sc.reference.spin)}, key=abs)
    say(STEPS[0])  # critical rate against the spin
    sweep = sampling_sweep(sc, w)
    crit = _from_sweep(sc, sweep)
    if sc.implementation is not None:
        say(STEPS[1])  # analysis at the scenario's rate
        rates = (crit.critical_sample_rate_hz, crit.critical_zoh_hz, crit.critical_frozen_zoh_hz)
        at = sampling_analysis(sc, confirm=False, critical=rates)  # the sweep's rates at this spin
        at = dataclasses.replace(
            at, confirmed_below=crit.confirmed_below, confirmed_above=crit.confirmed_above
        )
    else:
        at = crit
    fs, source = sample_rate, "given"
    if fs is None:
        if sc.implementation is not None:
            fs, source = sc.implementation.sample_rate, "scenario"
        else:
            fs, source = round_up(2.0 * at.critical_sample_rate_hz, 4), "2x critical"
    pt = dataclasses.replace(loop_point(sc, sample_rate=fs, delay=0.0), bandwidth_hz=None)
    say(STEPS[2])  # delay margin and actuator bandwidth
    dmax = max_delay(pt, rtol=RTOL)
    bwmin = min_actuator_bandwidth(pt, rtol=RTOL)
    m = sampled_steps(
        sc,
        Implementation(sample_rate=fs, delay=0.0 if sc.implementation is None else sc.implementation.delay),
    )
    say(STEPS[3])  # torque margin of the manoeuvre
    try:
        tm, tm_error = torque_margin(sc, sample_rate=fs, rtol=RTOL, steps_per_sample=m), ""
    except ParameterError as e:  # the manoeuvre fails without a limit, or at every limit
        tm, tm_error = None, str(e)
    say(STEPS[4])  # basin under a torque limit
    if at.stable is False:
        why = (
            f"the loop is unstable at {fs:.6g} Hz with the scenario's hardware (spectral "
            f"radius {at.spectral_radius:.4g} of the one-sample map), so every path diverges"
        )
        return ImplementingPdav(
            sweep, at, float(fs), source, dmax, bwmin, tm, None, None, m, RTOL, tm_error, skipped=why
        )
    basin = torque_basin(
        sc,
        None,
        basin_points,
        n_limits=BASIN_LIMITS,
        lowest=None if tm is None else 0.5 * min(tm.min_limit),
        horizon=BASIN_HORIZON * time_scale(sc.gains, "slowest"),
        sample_rate=fs,
        steps_per_sample=m,
    )
    say(STEPS[5])  # gyro noise
    noise = noise_effect(sc, noise_densities, sample_rate=fs, steps_per_sample=m, steady=True)
    return ImplementingPdav(sweep, at, float(fs), source, dmax, bwmin, tm, basin, noise, m, RTOL, tm_error)
