"""Confirmation of a stability boundary by nonlinear simulation of the sampled loop: a
one-degree pointing step below and above the critical rate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from pdav.analysis.sampled.sampled_map import LoopPoint, exact_jacobian
from pdav.analysis.sampled.zoh import spectral_radius
from pdav.model.implementation import Implementation, max_modelled_rate
from pdav.model.params import Scenario

__all__ = ["step_scenario", "confirm_boundary"]

# --------------------------------------------------------------------------------------
# Confirmation by nonlinear simulation
# --------------------------------------------------------------------------------------

#: fewest samples simulated on each side of a boundary, and RKMK4 steps per sample there
CONFIRM_SAMPLES = 64
CONFIRM_STEPS = 48


def step_scenario(pt: LoopPoint, sample_rate: float, degrees: float = 1.0, duration: float = 1.0) -> Scenario:
    """The loop of ``pt`` at ``sample_rate`` (Hz), started ``degrees`` off the spinning
    equilibrium about ``e1`` with a constant reference held for ``duration`` s (a step).
    Noise, bias, rate and torque limits off, as in the linearization; the delay and lag
    kept. The hold is the run's own length: a longer one would be sized (and refused) by
    the scenario's checks at its ``[integrator] sample_rate`` (a fast motor's 20 kHz output
    over 1000 s is 2e7 samples), though the sampled run never records it."""
    sc = pt.scenario
    ref = dataclasses.replace(sc.reference, segments=(), hold=duration, spin=pt.spin)
    return dataclasses.replace(
        sc,
        reference=ref,
        initial=dataclasses.replace(
            sc.initial, rotation_vector=(math.radians(degrees), 0.0, 0.0), omega=(0.0, 0.0, pt.spin)
        ),
        implementation=Implementation(sample_rate=sample_rate, delay=pt.delay),
        actuator=pt.actuator,
        sensors=None,
    )


def confirm_boundary(pt: LoopPoint, critical_hz: float, factors: tuple[float, float] = (0.8, 1.2)):
    """Simulate a 1-degree step at ``factors`` times ``critical_hz``; returns
    ``(diverged_below, converged_above)``.

    Diverged: ``Psi`` ends above 10 times its start (or stops being finite); converged:
    below 1e-3 of it. The run lasts long enough for the linear prediction to pass these
    by a wide margin, ``Psi ~ rho^(2k)`` reaching ``1e-4`` or ``1e4`` and twice that (a
    transient can grow first: the map is not normal), at least :data:`CONFIRM_SAMPLES`
    samples, rounded up to a power of two (each length compiles once).
    """
    from pdav.integrate.sampled_loop import simulate_sampled

    out = []
    top = max_modelled_rate(pt.delay)
    for fct in factors:
        # above the boundary, no higher than the delay allows (the boundary itself is below it)
        fs = min(fct * critical_hz, top)
        rho = spectral_radius(exact_jacobian(dataclasses.replace(pt, sample_rate=fs))[0])
        need = 2.0 * math.log(1e4) / (2.0 * max(abs(math.log(rho)), 1e-3))
        n = 1 << (max(CONFIRM_SAMPLES, min(4096, math.ceil(need))) - 1).bit_length()
        stepped = step_scenario(pt, fs, duration=n / fs)
        res = simulate_sampled(stepped, duration=n / fs, steps_per_sample=CONFIRM_STEPS)
        ratio = res.Psi[-1] / res.Psi[0]
        out.append(bool(not np.isfinite(ratio) or ratio > 10.0) if fct < 1.0 else bool(ratio < 1e-3))
    return tuple(out)
