"""A Monte Carlo campaign for a plain scenario (issue 25): ``pdav montecarlo --scenario F``
where ``F`` has no ``[dispersions]`` and no ``[specification]``.

The shipped campaign (``pdav/scenarios/montecarlo.toml``) is written for the paper's vehicle
and partly in absolute units (a 2 mm arm, a 100 us delay, 3e-4 % of pointing error); applied
to a 12 kg sensor head or a 3000 rad/s motor those numbers mean nothing. Here the same
spreads are made relative to the vehicle, and the specification is the vehicle's own:

- inertia: 2 % per principal moment, principal axes tilted by 1 mrad per axis (as shipped);
- mass 2 %, arm 20 % (the shipped 2 mm on the paper's 1 cm arm);
- gyro noise density spread by a lognormal factor (sigma 0.3) and a residual bias of
  1e-3 rad/s per axis, where the scenario has ``[sensors]``;
- the delay uniform between 0 and twice the scenario's, where it has one; the actuator's
  lag corner by a lognormal factor (sigma 0.1) and its torque limit by 5 % (common to
  the axes), where it has them;
- specification: no worse than :data:`MARGIN` times the nominal vehicle's own run, in the
  largest pointing angle and the largest spin error (each where the nominal one is not 0).

The settings (samples, seed, chunking) are the ``[campaign]`` table's if the file has one,
else the defaults of :class:`pdav.model.dispersions.CampaignSettings`.
"""

from __future__ import annotations

from typing import Any

from pdav.errors import ScenarioError
from pdav.model.dispersions import CampaignSettings, Specification
from pdav.model.params import Scenario

__all__ = ["MARGIN", "plain_dispersions", "plain_specification"]

#: a draw passes if its errors are at most this many times the nominal vehicle's
MARGIN = 2.0


def plain_dispersions(base: Scenario) -> dict[str, dict[str, Any]]:
    """The ``[dispersions]`` table for ``base`` (see the module docstring)."""
    d: dict[str, dict[str, Any]] = {
        "plant.inertia_moments": {"distribution": "normal", "std": 0.02, "apply": "relative"},
        "plant.inertia_tilt": {"distribution": "normal", "std": 0.001, "apply": "offset"},
        "plant.mass": {"distribution": "normal", "std": 0.02, "apply": "relative"},
        "plant.arm": {"distribution": "normal", "std": 0.2, "apply": "relative"},
    }
    sen, impl, act = base.sensors, base.implementation, base.actuator
    if sen is not None:
        if sen.gyro_noise_density > 0.0:
            d["sensors.gyro_noise_density"] = {"distribution": "lognormal", "sigma": 0.3, "apply": "factor"}
        d["sensors.gyro_bias"] = {"distribution": "normal", "std": 1e-3, "apply": "offset"}
    if impl is not None and impl.delay > 0.0:
        d["implementation.delay"] = {
            "distribution": "uniform",
            "low": 0.0,
            "high": 2.0 * impl.delay,
            "apply": "value",
        }
    if act is not None:
        if act.bandwidth_hz is not None:
            d["actuator.bandwidth_hz"] = {"distribution": "lognormal", "sigma": 0.1, "apply": "factor"}
        if act.torque_limit is not None:
            d["actuator.torque_limit"] = {
                "distribution": "normal",
                "std": 0.05,
                "apply": "relative",
                "common": True,
            }
    return d


def plain_specification(base: Scenario, settings: CampaignSettings, duration: float) -> Specification:
    """No worse than :data:`MARGIN` times the nominal vehicle's run of ``duration`` s."""
    from pdav.analysis.robustness.sample_metrics import evaluate_scenarios

    m = evaluate_scenarios(
        [base], duration=duration, steps_per_sample=settings.steps_per_sample, specification=Specification()
    )
    if bool(m.diverged[0]):
        raise ScenarioError("the nominal vehicle itself diverges: there is no run to hold the draws to")
    deg, spin = float(m.pointing_error_deg[0]), float(m.spin_error[0])
    spec = Specification(
        max_pointing_error_deg=MARGIN * deg if deg > 0.0 else None,
        max_spin_error=MARGIN * spin if spin > 0.0 else None,
    )
    if not spec.criteria:
        raise ScenarioError("the nominal run has no pointing or spin error: give a [specification]")
    return spec
