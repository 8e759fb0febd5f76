"""The designed gains confirmed by nonlinear simulation of the sampled loop (issue 24): the
scenario's manoeuvre at the worst value of each uncertainty family converges, and a small
perturbation at the binding point decays at the predicted rate."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from pdav.analysis.robustness.gain_design import (
    DesignProblem,
    UncertaintyPoint,
    scaled_inertia_plant,
    scaled_model,
)
from pdav.analysis.sampled.confirm import step_scenario
from pdav.analysis.sampled.sampled_map import loop_point
from pdav.analysis.sampled.saturation import pointing_error_deg
from pdav.analysis.sampled.zoh import reduced
from pdav.model.params import Gains, Scenario

__all__ = ["DesignConfirmation", "at_point", "confirm_design", "measured_decay"]

#: RKMK4 steps per sample in the confirmation runs (as the sampling analysis' confirmation)
STEPS = 48
#: the perturbation: 0.1 degree off the equilibrium, in the linear regime, far above rounding
#: after the twenty time constants the fit needs
PERTURBATION_DEG = 0.1


@dataclass(frozen=True)
class DesignConfirmation:
    """What the nonlinear sampled loop shows for the designed gains.

    Attributes:
        manoeuvre: per family, ``{"value", "converged", "final_pointing_error_deg",
            "peak_torque"}`` of the scenario's manoeuvre at that family's worst value.
        predicted_decay_rate, measured_decay_rate: the binding point's ``sigma`` and the
            rate a 0.01-degree perturbation decays at there (1/s).
        peak_torque: the largest ``|torque|`` component of the nominal manoeuvre (N m);
            torque_limit: the scenario's ``[actuator] torque_limit`` (N m) or None.
    """

    manoeuvre: dict[str, dict[str, Any]]
    predicted_decay_rate: float
    measured_decay_rate: float
    peak_torque: float
    torque_limit: tuple[float, float, float] | None

    @property
    def decay_agrees(self) -> bool:
        """The measured rate within 5 % of the predicted one."""
        return abs(self.measured_decay_rate - self.predicted_decay_rate) <= 0.05 * abs(
            self.predicted_decay_rate
        )

    @property
    def converged(self) -> bool:
        return all(m["converged"] for m in self.manoeuvre.values())

    def to_dict(self) -> dict[str, Any]:
        return {
            "manoeuvre": self.manoeuvre,
            "all_converged": self.converged,
            "predicted_decay_rate": self.predicted_decay_rate,
            "measured_decay_rate": self.measured_decay_rate,
            "decay_agrees": self.decay_agrees,
            "peak_torque": self.peak_torque,
            "torque_limit": None if self.torque_limit is None else list(self.torque_limit),
        }


def at_point(sc: Scenario, p: UncertaintyPoint) -> Scenario:
    """``sc`` at one uncertainty point: the applied torque scaled (a controller model whose
    eq:u is ``k`` times the nominal one), the delay, or the plant's inertia scaled (the
    controller keeping the nominal model)."""
    impl = sc.sampled_implementation
    if p.kind == "gain":
        return dataclasses.replace(sc, controller_model=scaled_model(sc.controller_plant, p.value))
    if p.kind == "delay":
        return dataclasses.replace(sc, implementation=dataclasses.replace(impl, delay=p.value))
    model = sc.controller_plant
    return dataclasses.replace(sc, plant=scaled_inertia_plant(sc.plant, p.value), controller_model=model)


def measured_decay(t: np.ndarray, y: np.ndarray, rate: float, next_rate: float) -> float:
    """The decay rate (1/s) of ``y`` (> 0), a log-linear fit over twelve predicted time
    constants ``1/rate``, started once the next-slowest mode (``next_rate``) has fallen to
    1e-3 of the slowest (from two to eight time constants). Twelve: the pointing angle of an
    elliptic mode wobbles at twice its turn rate, and a short fit would follow the wobble
    (measured on the paper's vehicle: 5 % off over six, 0.2 % over twelve)."""
    tau = 1.0 / rate
    gap = next_rate - rate
    t1 = (
        2.0 * tau
        if not math.isfinite(gap) or gap <= 0
        else min(max(2.0 * tau, math.log(1e3) / gap), 8.0 * tau)
    )
    keep = (t >= t1) & (t <= t1 + 12.0 * tau) & (y > 1e-12 * y[0])
    if keep.sum() < 4:
        return math.nan
    return float(-np.polyfit(t[keep], np.log(y[keep]), 1)[0])


def _rates(prob: DesignProblem, i: int, a: float, g: float) -> tuple[float, float]:
    """The slowest and the next-slowest decay rates (1/s) of point ``i``'s loop."""
    M = reduced(prob.points[i].matrices(np.array(a), np.array(g)))
    mods = np.sort(np.abs(np.linalg.eigvals(M)))[::-1]
    rho = mods[0]
    rest = mods[mods < rho * (1.0 - 1e-6)]
    nxt = rest[0] if len(rest) else 0.0
    fs = prob.sample_rate
    return -math.log(rho) * fs, (-math.log(nxt) * fs if nxt > 0 else math.inf)


class Manoeuvres(NamedTuple):
    """What the confirmation flies (:func:`manoeuvre_runs`)."""

    base: Scenario  # the designed gains at the design's rate, no sensor noise
    worst: dict[str, int]  # each family's worst point: kind -> index into prob.points
    radii: np.ndarray  # the spectral radius of every point at the designed gains
    scenarios: list[Scenario]  # the worst points' manoeuvres in that order, then base


def manoeuvre_runs(prob: DesignProblem, gains: Gains) -> Manoeuvres:
    """The manoeuvres :func:`confirm_design` flies for ``gains`` (``bench_design.py`` times
    the same ones)."""
    base = dataclasses.replace(prob.scenario, gains=gains, sensors=None)
    base = dataclasses.replace(
        base, implementation=dataclasses.replace(base.sampled_implementation, sample_rate=prob.sample_rate)
    )
    radii = prob.radii(np.array(gains.Lambda / gains.eta), np.array(gains.gamma))
    worst: dict[str, int] = {}
    for kind in dict.fromkeys(p.kind for p in prob.points):
        idx = [i for i, p in enumerate(prob.points) if p.kind == kind]
        worst[kind] = max(idx, key=lambda i: radii[i])
    return Manoeuvres(base, worst, radii, [*(at_point(base, prob.points[i]) for i in worst.values()), base])


def confirm_design(prob: DesignProblem, gains: Gains, binding: int) -> DesignConfirmation:
    """Simulate the designed ``gains`` as :class:`DesignConfirmation` says.

    The manoeuvre at each family's worst point and the nominal one are one batch of the
    sampled engine (:func:`pdav.integrate.sampled_batch.simulate_sampled_batch`: threads,
    and the SIMD lanes for a block or more of runs), the same numbers bit for bit as a
    run of each alone (``tests/test_sampled_kernels.py``)."""
    from pdav.integrate.sampled_batch import simulate_sampled_batch
    from pdav.integrate.sampled_loop import simulate_sampled

    a, g = gains.Lambda / gains.eta, gains.gamma
    base, worst, radii, scenarios = manoeuvre_runs(prob, gains)
    runs = simulate_sampled_batch(scenarios, steps_per_sample=STEPS)
    out: dict[str, dict[str, Any]] = {}
    for k, (kind, i) in enumerate(worst.items()):
        err = pointing_error_deg(runs.Psi[k])
        # settled: finite, within 0.1 degree over the last 5 % of the run and not growing there
        # (a scaled torque leaves a small forced error where gravity turns with the spin)
        m = max(2, len(err) // 20)
        tail, before = err[-m:], err[-2 * m : -m]
        ok = bool(np.all(np.isfinite(err)) and tail.max() < 0.1 and tail.max() <= 1.5 * before.max() + 1e-9)
        tpk = runs.torque_peak[k]
        tq = float(np.abs(tpk).max()) if np.all(np.isfinite(tpk)) else math.inf
        out[kind] = {
            "value": prob.points[i].value,
            "spectral_radius": float(radii[i]),
            "converged": ok,
            "final_pointing_error_deg": float(err[-1]),
            "peak_torque": tq,
        }
    peak = float(np.abs(runs.torque_peak[-1]).max())
    # the perturbation at the binding point: its pointing angle |q x q_d| = |(R e3)_perp|
    # (q_d = e3 on the hold), free of the rounding floor of 1 - q . q_d
    sc = at_point(base, prob.points[binding])
    rate, next_rate = _rates(prob, binding, a, g)
    pt = loop_point(sc, sample_rate=prob.sample_rate)
    n = 1 << (int(math.ceil(21.0 / rate * prob.sample_rate)) - 1).bit_length()
    stepped = step_scenario(pt, prob.sample_rate, degrees=PERTURBATION_DEG, duration=n / prob.sample_rate)
    res = simulate_sampled(stepped, duration=n / prob.sample_rate, steps_per_sample=STEPS)
    measured = measured_decay(res.t, np.hypot(res.R[:, 0, 2], res.R[:, 1, 2]), rate, next_rate)
    limit = None if base.actuator is None else base.actuator.torque_limit
    return DesignConfirmation(out, rate, measured, peak, limit)
