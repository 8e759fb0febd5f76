"""The summary of one run of the sampled loop: what ``pdav simulate`` reports for a
scenario with an ``[implementation]`` section (issue 14).

The metrics are the tracking case's (:class:`pdav.analysis.tracking.metrics.TrackingSummary`), taken
at the sample instants ``t_k`` where the controller reads the state (the continuous run
takes them at every integration step): the pointing error ``Psi% = 100 Psi / 2``, the spin
error ``|e_omega3|``, the torque on the body (after delay, actuator lag and saturation) and
the commands ``u_k`` the controller asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from pdav.integrate.sampled_loop import SampledResult
from pdav.model.implementation import implementation_warnings
from pdav.so3_array import orthogonality_error

__all__ = ["SampledSummary", "sampled_summary"]


@dataclass(frozen=True)
class SampledSummary:
    """Maxima over the sample instants of a sampled run (SI units; Psi% in %).

    ``max_torque``: the largest ``|tau|`` of the torque on the body (N m, after the actuator)
    at the sample instants; ``max_torque_components``: the largest ``|tau_i|`` over every
    instant (also between samples, where a delay switches the command);
    ``max_command_components``: the commands ``u_k`` (N m); ``final_pointing_error_percent``
    at the end; ``orthogonality_error``: ``max |R^T R - I|`` over the samples; ``diverged``:
    the state stopped being finite or ``Psi`` reached 1 (90 degrees off), first at
    ``diverged_at_s``; ``controller``: where eq:u came from (``pdav``, or the C export ``c``
    / ``c32``). Where the state stopped being finite the maxima are NaN (``null`` in JSON:
    unbounded), never the maxima of the few samples before it (issue 27 item 3).
    """

    loop: str
    max_pointing_error_percent: float
    final_pointing_error_percent: float
    max_spin_error: float
    max_torque: float
    max_torque_components: tuple[float, float, float]
    max_command_components: tuple[float, float, float]
    orthogonality_error: float
    diverged: bool
    sample_rate_hz: float
    delay_s: float
    samples: int
    steps_per_sample: int
    duration: float
    wall_time: float
    reference: str
    warnings: tuple[str, ...]
    controller: str = "pdav"
    diverged_at_s: float | None = None

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        for k in ("max_torque_components", "max_command_components", "warnings"):
            d[k] = list(d[k])
        return d


def _nanmax(x: np.ndarray, axis=None):
    x = np.where(np.isfinite(x), x, np.nan)
    with np.errstate(invalid="ignore"):
        return np.nanmax(x, axis=axis) if np.isfinite(x).any() else math.nan


def _axis_maxima(x: np.ndarray) -> tuple[float, float, float]:
    """Per-axis maxima of the finite entries of ``x`` (n, 3); NaN on every axis if none is finite."""
    a, b, c = (float(v) for v in np.broadcast_to(_nanmax(x, axis=0), (3,)))
    return a, b, c


def sampled_summary(res: SampledResult) -> SampledSummary:
    """The :class:`SampledSummary` of ``res``."""
    sc = res.scenario
    impl = sc.sampled_implementation
    drift = orthogonality_error(res.R)
    bad = ~np.isfinite(res.Psi) | (res.Psi >= 1.0)
    at = float(res.t[int(np.argmax(bad))]) if bad.any() else None
    unbounded = not np.all(np.isfinite(res.Psi))
    nan3 = (math.nan, math.nan, math.nan)

    def m(x: float) -> float:
        return math.nan if unbounded else float(x)

    return SampledSummary(
        loop="sampled",
        max_pointing_error_percent=m(100.0 * _nanmax(res.Psi) / 2.0),  # Psi% = 100 Psi / 2
        final_pointing_error_percent=float(100.0 * res.Psi[-1] / 2.0),
        max_spin_error=m(_nanmax(np.abs(res.e_omega[:, 2]))),
        max_torque=m(_nanmax(np.linalg.norm(res.torque, axis=1))),
        max_torque_components=nan3 if unbounded else _axis_maxima(res.torque_peak),
        max_command_components=nan3 if unbounded else _axis_maxima(np.abs(res.u)),
        orthogonality_error=float(_nanmax(drift)),
        diverged=res.diverged,
        sample_rate_hz=float(impl.sample_rate),
        delay_s=float(impl.delay),
        samples=int(res.t.size - 1),
        steps_per_sample=int(res.steps_per_sample),
        duration=float(res.t[-1]),
        wall_time=float(res.wall_time),
        reference=sc.reference.kind,
        warnings=tuple(implementation_warnings(sc)),
        controller=res.controller,
        diverged_at_s=at,
    )
