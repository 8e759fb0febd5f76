"""``pdav design``: the fastest robust gains for the scenario's hardware, or that none exist
and the sample rate that would do (issue 24; the search: :mod:`.gain_design`, the
confirmation: :mod:`.design_confirm`, semantics: docs/design_gains.md)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pdav.analysis.robustness.design_confirm import DesignConfirmation, confirm_design
from pdav.analysis.robustness.gain_design import DesignProblem, design_problem, search_plane
from pdav.model.design_spec import DesignSpec
from pdav.model.implementation import MAX_DELAY_PERIODS, max_modelled_rate
from pdav.model.params import Gains, Scenario

__all__ = ["GainDesign", "design", "max_search_rate", "min_feasible_sample_rate"]

#: the sample-rate answer is bracketed by factors of 2 up to this many times, then bisected
MAX_DOUBLINGS = 10
RATE_TOLERANCE = 0.01


def _best_sigma(sc: Scenario, fs: float, spec: DesignSpec) -> float:
    return search_plane(design_problem(sc, fs, spec), points=32, zooms=1).sigma


def max_search_rate(sc: Scenario, start: float) -> float:
    """The highest sample rate (Hz) the rate search may try from ``start``: ``2^10`` times it,
    or lower where the scenario's delay (kept in seconds) would pass
    :data:`~pdav.model.implementation.MAX_DELAY_PERIODS` sample periods there, the most the
    sampled loop models (a 1 ms delay allows at most 8 kHz; issue 27, item 2)."""
    impl = sc.implementation
    top = min(start * 2.0**MAX_DOUBLINGS, max_modelled_rate(0.0 if impl is None else impl.delay))
    return max(top, start)


def min_feasible_sample_rate(
    sc: Scenario,
    spec: DesignSpec,
    start: float,
    feasible_at_start: bool,
    progress: Callable[[], None] | None = None,
) -> float | None:
    """The lowest sample rate (Hz, delay kept in seconds) at which some gains meet ``spec``,
    to 1 %: bracketed by factors of two from ``start``, then bisected geometrically. ``None``
    when even :func:`max_search_rate` does not do."""
    lo, hi = (None, start) if feasible_at_start else (start, None)
    f = start
    top = max_search_rate(sc, start)
    for _ in range(MAX_DOUBLINGS):
        if not feasible_at_start and f >= top:
            break
        f = f / 2 if feasible_at_start else min(f * 2, top)
        ok = _best_sigma(sc, f, spec) > 0
        if progress is not None:
            progress()
        if feasible_at_start and not ok:
            lo = f
            break
        if not feasible_at_start and ok:
            hi = f
            break
        if feasible_at_start:
            hi = f
    if lo is None:
        return hi  # feasible down to start / 2^10: the hardware is not the limit
    if hi is None:
        return None
    while hi / lo > 1.0 + RATE_TOLERANCE:
        mid = math.sqrt(lo * hi)
        if _best_sigma(sc, mid, spec) > 0:
            hi = mid
        else:
            lo = mid
        if progress is not None:
            progress()
    return float(hi)


@dataclass(frozen=True)
class GainDesign:
    """The result of :func:`design`.

    Attributes:
        feasible: some gains meet the spec (``decay_rate > 0``).
        gains: the designed gains (``eta`` kept from the scenario, ``Lambda = a eta``), or
            those that come closest when none meet it.
        decay_rate: ``sigma = -ln(rho_worst) / T`` of those gains (1/s).
        worst_case: where it binds: ``{"kind": gain | delay | inertia, "value",
            "spectral_radius"}`` (value: torque scale, total delay in s, inertia scale).
        scenario_decay_rate: ``sigma`` of the scenario's own gains under the same spec
            (``None`` where they fail it); scenario_worst_case: where theirs binds.
        min_feasible_sample_rate_hz: the lowest rate at which the spec is feasible (to 1 %,
            the delay kept in seconds), ``None`` if none up to ``max_searched_rate_hz``.
        max_searched_rate_hz: the highest rate the search may try (:func:`max_search_rate`):
            1024 times the scenario's, or where its delay becomes 8 sample periods.
        sample_rate_hz, delay_s, bandwidth_hz: the hardware; spec: the ``[design]`` section.
        optimum_on_boundary: the best point lay on the searched plane's edge after widening.
        confirmation: the nonlinear check (:class:`DesignConfirmation`), ``None`` if skipped.
        plane: ``(a (n,), gamma (m,), sigma (m, n))`` of the coarse search (1/s).
        rates: ``(sample rates (Hz), sigma of the designed gains, sigma of the scenario's)``.
        wall_time: seconds.
    """

    feasible: bool
    gains: Gains
    decay_rate: float
    worst_case: dict[str, Any]
    scenario_decay_rate: float | None
    scenario_worst_case: dict[str, Any]
    min_feasible_sample_rate_hz: float | None
    max_searched_rate_hz: float
    sample_rate_hz: float
    delay_s: float
    bandwidth_hz: float | None
    spec: DesignSpec
    optimum_on_boundary: bool
    confirmation: DesignConfirmation | None
    scenario: Scenario = field(repr=False)
    plane: tuple[np.ndarray, np.ndarray, np.ndarray] = field(repr=False)
    rates: tuple[np.ndarray, np.ndarray, np.ndarray] = field(repr=False)
    wall_time: float = 0.0

    @property
    def rate_answer(self) -> str:
        """The lowest feasible rate in words: ``"2343 Hz"``, or why there is none."""
        if self.min_feasible_sample_rate_hz is not None:
            return f"{self.min_feasible_sample_rate_hz:.4g} Hz"
        top = self.max_searched_rate_hz
        if top < self.sample_rate_hz * 2.0**MAX_DOUBLINGS * (1.0 - 1e-6):
            return (
                f"none up to {top:.4g} Hz, where the {self.delay_s:g} s delay reaches {MAX_DELAY_PERIODS} "
                "sample periods, the most pdav models"
            )
        return f"none up to {top:.4g} Hz ({2**MAX_DOUBLINGS} times this rate)"

    @property
    def scenario_feasible(self) -> bool:
        return self.scenario_decay_rate is not None

    def designed_scenario(self) -> Scenario:
        """The scenario with the designed gains (what ``design.toml`` holds)."""
        import dataclasses

        return dataclasses.replace(self.scenario, gains=self.gains)

    def to_dict(self) -> dict[str, Any]:
        g = self.gains
        return {
            "feasible": self.feasible,
            "gains": {"Lambda": g.Lambda, "eta": g.eta, "gamma": g.gamma},
            "a": g.Lambda / g.eta,
            "decay_rate": self.decay_rate,
            "worst_case": self.worst_case,
            "scenario_feasible": self.scenario_feasible,
            "scenario_decay_rate": self.scenario_decay_rate,
            "scenario_worst_case": self.scenario_worst_case,
            "min_feasible_sample_rate_hz": self.min_feasible_sample_rate_hz,
            "max_searched_rate_hz": self.max_searched_rate_hz,
            "sample_rate_hz": self.sample_rate_hz,
            "delay_s": self.delay_s,
            "bandwidth_hz": self.bandwidth_hz,
            "spec": self.spec.to_dict(),
            "optimum_on_boundary": self.optimum_on_boundary,
            "confirmation": None if self.confirmation is None else self.confirmation.to_dict(),
            "wall_time": self.wall_time,
        }

    def to_xarray(self):
        import xarray as xr

        a, g, s = self.plane
        fs, sd, ss = self.rates
        return xr.Dataset(
            {
                "sigma": (("gamma", "a"), s, {"units": "1/s", "long_name": "worst-case decay rate"}),
                "sigma_designed": ("sample_rate", sd, {"units": "1/s"}),
                "sigma_scenario": ("sample_rate", ss, {"units": "1/s"}),
            },
            coords={
                "a": ("a", a, {"units": "1/s", "long_name": "Lambda / eta"}),
                "gamma": ("gamma", g, {"units": "1/s"}),
                "sample_rate": ("sample_rate", fs, {"units": "Hz"}),
            },
            attrs={"feasible": int(self.feasible), "decay_rate_per_s": self.decay_rate},
        )


def _case(prob: DesignProblem, a: float, g: float) -> tuple[float, dict[str, Any]]:
    """``(sigma, worst case)`` of the gains ``(a, g)``: the binding point and its radius."""
    r = prob.radii(np.array(a), np.array(g))
    i = int(np.argmax(r))
    p = prob.points[i]
    return float(-np.log(r[i]) / prob.period), {
        "kind": p.kind,
        "value": p.value,
        "spectral_radius": float(r[i]),
    }


def design(
    sc: Scenario,
    *,
    confirm: bool = True,
    progress: Callable[[float], None] | None = None,
) -> GainDesign:
    """The gains that maximize the worst-case decay rate of the scenario's sampled loop under
    its ``[design]`` spec (defaults: 6 dB, no extra delay, 20 % inertia); see the module
    docstring. ``progress(fraction)`` is called as the work advances."""
    start = time.perf_counter()
    spec = sc.design or DesignSpec()
    impl = sc.sampled_implementation
    steps = [0]
    total = 30.0

    def tick() -> None:
        steps[0] += 1
        if progress is not None:
            progress(min(0.99, steps[0] / total))

    prob = design_problem(sc, spec=spec)
    g0 = sc.gains
    a0 = g0.Lambda / g0.eta
    best = search_plane(prob, include=(a0, g0.gamma), progress=tick)
    gains = Gains(Lambda=best.a * g0.eta, eta=g0.eta, gamma=best.gamma)
    sigma, worst = _case(prob, best.a, best.gamma)
    s_sigma, s_worst = _case(prob, a0, g0.gamma)
    feasible = sigma > 0.0
    fmin = min_feasible_sample_rate(sc, spec, prob.sample_rate, feasible, progress=tick)
    # sigma against the sample rate, for both sets of gains
    search_top = max_search_rate(sc, prob.sample_rate)
    rates = np.geomspace(prob.sample_rate / 4, min(prob.sample_rate * 4, search_top), 9)
    sd, ss = np.empty(len(rates)), np.empty(len(rates))
    for i, f in enumerate(rates):
        pr = design_problem(sc, float(f), spec)
        sd[i] = pr.decay(np.array(best.a), np.array(best.gamma))[0]
        ss[i] = pr.decay(np.array(a0), np.array(g0.gamma))[0]
        tick()
    confirmation = confirm_design(prob, gains, best.binding) if (confirm and feasible) else None
    if progress is not None:
        progress(1.0)
    return GainDesign(
        feasible=feasible,
        gains=gains,
        decay_rate=sigma,
        worst_case=worst,
        scenario_decay_rate=s_sigma if s_sigma > 0 else None,
        scenario_worst_case=s_worst,
        min_feasible_sample_rate_hz=fmin,
        max_searched_rate_hz=search_top,
        sample_rate_hz=prob.sample_rate,
        delay_s=impl.delay,
        bandwidth_hz=None if sc.actuator is None else sc.actuator.bandwidth_hz,
        spec=spec,
        optimum_on_boundary=best.on_boundary,
        confirmation=confirmation,
        scenario=sc,
        plane=(best.grid_a, best.grid_gamma, best.grid_sigma),
        rates=(rates, sd, ss),
        wall_time=time.perf_counter() - start,
    )
