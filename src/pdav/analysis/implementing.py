"""The numbers of the report's "Implementing PDAV" section, in one result (issue 14 item 5).

:func:`implementing_pdav` gathers: the critical zero-order-hold rate against the spin
(:func:`pdav.analysis.sampling.sampling_sweep`, each boundary confirmed by simulation), the
full analysis at the scenario's spin (:func:`pdav.analysis.sampling.sampling_analysis`),
and at one hardware rate (the scenario's ``[implementation]`` rate, else twice the critical
rate): the delay margin with an ideal actuator, the lowest actuator lag bandwidth without
delay, and the torque limit below which the scenario's manoeuvre fails
(:func:`pdav.analysis.saturation.torque_margin`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pdav.analysis.sampling import (
    SamplingResult,
    SamplingSweep,
    loop_point,
    max_delay,
    min_actuator_bandwidth,
    sampling_analysis,
    sampling_sweep,
)
from pdav.analysis.saturation import TorqueMargin, torque_margin
from pdav.model.params import Scenario

__all__ = ["ImplementingPdav", "implementing_pdav", "DEFAULT_SPINS"]

#: spins (rad/s) of the sweep: a decade below to six times above the paper's 1000 rad/s
DEFAULT_SPINS = (100.0, 250.0, 500.0, 1000.0, 2000.0, 4000.0, 6000.0)


@dataclass(frozen=True)
class ImplementingPdav:
    """``sweep`` (critical rate against spin), ``at_spin`` (the scenario's spin), and at
    ``sample_rate_hz``: ``max_delay_s`` (ideal actuator), ``min_actuator_bandwidth_hz`` (no
    delay), ``torque`` (the torque margin of the manoeuvre)."""

    sweep: SamplingSweep
    at_spin: SamplingResult
    sample_rate_hz: float
    max_delay_s: float
    min_actuator_bandwidth_hz: float
    torque: TorqueMargin

    def to_dict(self) -> dict:
        return {
            "sweep": self.sweep.to_dict(),
            "at_spin": self.at_spin.to_dict(),
            "sample_rate_hz": self.sample_rate_hz,
            "max_delay_s": self.max_delay_s,
            "min_actuator_bandwidth_hz": self.min_actuator_bandwidth_hz,
            "torque": self.torque.to_dict(),
        }


def implementing_pdav(
    sc: Scenario,
    spins: Sequence[float] = DEFAULT_SPINS,
    *,
    sample_rate: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> ImplementingPdav:
    """Everything the "Implementing PDAV" section reports (see the module docstring).

    The hardware rate: ``sample_rate`` (Hz), else the scenario's, else twice the critical
    rate at the scenario's spin. Costs about a minute for the paper on two cores.
    """

    def say(what: str) -> None:
        if progress is not None:
            progress(what)

    say("critical rate against the spin")
    sweep = sampling_sweep(sc, spins)
    say("analysis at the scenario's spin")
    at = sampling_analysis(sc)
    fs = sample_rate
    if fs is None:
        fs = (
            sc.implementation.sample_rate
            if sc.implementation is not None
            else 2.0 * at.critical_sample_rate_hz
        )
    pt = loop_point(sc, sample_rate=fs, delay=0.0)
    pt = dataclasses.replace(pt, bandwidth_hz=None)
    say("delay margin and actuator bandwidth")
    dmax = max_delay(pt)
    bwmin = min_actuator_bandwidth(pt)
    say("torque margin of the manoeuvre")
    tm = torque_margin(sc, sample_rate=fs)
    return ImplementingPdav(sweep, at, float(fs), dmax, bwmin, tm)
