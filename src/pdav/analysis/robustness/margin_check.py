"""Every margin confirmed by a nonlinear simulation: a perturbation just inside and just
outside it, and the rate at which the distance from the equilibrium converges or diverges."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np

from pdav.analysis.robustness.channel_margins import (
    ChannelMargin,
)
from pdav.analysis.robustness.disk_margin import (
    DiskMargin,
)
from pdav.analysis.robustness.loop_model import LoopModel
from pdav.analysis.robustness.perturbations import (
    Perturbation,
    perturbed_flows,
    perturbed_rate,
)
from pdav.model.params import Scenario

__all__ = ["MarginCheck", "check_margins"]


# --------------------------------------------------------------------------------------
# Confirmation by nonlinear simulation
# --------------------------------------------------------------------------------------

#: Start of every check (body chart): 1e-6 rad of tilt and 2e-4 rad/s of rate error, in a
#: generic direction so that every mode is excited; small, so that a diverging run stays
#: linear over four decades of growth before :data:`DIVERGED`.
CHECK_X0 = np.array([1.0e-6, -0.6e-6, 0.0, 2e-4, 1.5e-4, -1e-4])
#: Beyond this distance from the equilibrium a run is taken as diverged (and the rate fit
#: stops there: the linear regime ends long before).
DIVERGED = 1e-2


@dataclass(frozen=True)
class MarginCheck:
    """One nonlinear run with the torque perturbed just inside or just outside a margin.

    ``margin`` (what is checked), ``side`` ("inside"/"outside"), ``setting`` (the factor,
    lag or disk radius applied, in the margin's unit), ``linear_rate`` (1/s, largest real
    part of the perturbed linear loop), ``measured_rate`` (1/s, slope of ``log`` distance
    over the second half of the run or until :data:`DIVERGED`), ``growth`` (distance at the
    end over at the start; the distance is ``|(eta1, eta2, dw / |omega_d|)|``), ``stable``
    (the verdict of the run: it converged), ``expected_stable``.
    """

    margin: str
    side: str
    setting: float
    unit: str
    linear_rate: float
    measured_rate: float
    growth: float
    stable: bool
    expected_stable: bool
    t: np.ndarray = field(repr=False)
    distance: np.ndarray = field(repr=False)

    @property
    def confirmed(self) -> bool:
        return self.stable == self.expected_stable

    def to_dict(self) -> dict[str, Any]:
        keys = ("margin", "side", "setting", "unit", "linear_rate", "measured_rate", "growth", "stable",
                "expected_stable")  # fmt: skip
        d = {k: getattr(self, k) for k in keys}
        d["confirmed"] = self.confirmed
        return d


def _distance(x: np.ndarray, spin: float) -> np.ndarray:
    return np.sqrt(x[:, 0] ** 2 + x[:, 1] ** 2 + np.sum(x[:, 3:] ** 2, axis=1) / spin**2)


def _rate(t: np.ndarray, dist: np.ndarray, d0: float) -> float:
    """Slope of ``log dist`` over the second half of the run's linear regime: from the start
    until the distance leaves ``(1e-6 d0, DIVERGED)`` (rounding of the chart's ``log`` below,
    the nonlinear regime above)."""
    ok = np.isfinite(dist) & (dist < DIVERGED) & (dist > 1e-6 * d0)
    n = int(np.argmin(ok)) if not ok.all() else ok.size
    lo = n // 2
    if n - lo < 3:
        return math.nan
    return float(np.polyfit(t[lo:n], np.log(dist[lo:n]), 1)[0])


def _verdict(dist: np.ndarray, rate: float, growth: float) -> bool:
    """Converged: stayed finite and below :data:`DIVERGED`, and the fitted rate of its linear
    regime is negative (where too few samples lie above the rounding floor to fit one, the
    run must have ended below its start)."""
    if not (np.all(np.isfinite(dist)) and np.max(dist) < DIVERGED):
        return False
    return bool(rate < 0.0) if math.isfinite(rate) else bool(growth < 1.0)


def _cases(lm: LoopModel, ch: tuple[ChannelMargin, ...], dm: DiskMargin, rel: float, a_max: float):
    """``(margin, side, setting, unit, Perturbation, expected_stable)`` for every check."""
    cases = []
    for i, c in enumerate(ch):
        name = c.channel
        if c.gain_lower > 0.0:
            cases.append((f"{name} lower gain", "inside", c.gain_lower * (1 + rel), "x",
                          Perturbation.gain(i, c.gain_lower * (1 + rel)), True))  # fmt: skip
            cases.append((f"{name} lower gain", "outside", c.gain_lower * (1 - rel), "x",
                          Perturbation.gain(i, c.gain_lower * (1 - rel)), False))  # fmt: skip
        else:  # no lower limit: a small gain still stabilizes
            cases.append((f"{name} lower gain", "inside", 0.05, "x", Perturbation.gain(i, 0.05), True))
        if math.isfinite(c.gain_upper):
            cases.append((f"{name} upper gain", "inside", c.gain_upper * (1 - rel), "x",
                          Perturbation.gain(i, c.gain_upper * (1 - rel)), True))  # fmt: skip
            cases.append((f"{name} upper gain", "outside", c.gain_upper * (1 + rel), "x",
                          Perturbation.gain(i, c.gain_upper * (1 + rel)), False))  # fmt: skip
        else:  # no upper limit: a large gain still stabilizes
            cases.append((f"{name} upper gain", "inside", 10.0, "x", Perturbation.gain(i, 10.0), True))
        if not c.phase_checkable:
            continue
        for side, f, stable in (("inside", 1 - rel, True), ("outside", 1 + rel, False)):
            lag = c.lag_margin * f
            if lag < 180.0:
                cases.append((f"{name} phase", side, lag, "deg",
                              Perturbation.phase_lag(i, lag, c.crossovers[0]), stable))  # fmt: skip
    for side, f, stable in (("inside", 1 - rel, True), ("outside", 1 + rel, False)):
        cases.append(("disk (all channels)", side, dm.alpha * f, "alpha",
                      Perturbation.disk(dm.worst_delta, dm.frequency, f, a_max), stable))  # fmt: skip
    return cases


def check_margins(
    scenario: Scenario, lm: LoopModel, ch: tuple[ChannelMargin, ...], dm: DiskMargin, *,
    rel: float = 0.1, duration: float | None = None, step: float | None = None, n_samples: int = 250,
    spin: float | None = None, progress=None,
) -> tuple[MarginCheck, ...]:  # fmt: skip
    """Run every margin just inside (``1 - rel`` of the way) and just outside (``1 + rel``).

    Gains are scaled by ``1 +- rel``, phase lags by ``1 -+ rel``, the disk radius by ``1 -+
    rel``; a margin that does not exist (infinite gain margin) is run at a gain well inside
    (10x, 0.05x) only. ``duration`` (s) and ``step`` (s) are shared by every run, so the
    flow compiles once. Defaults: ``step = min(1e-5, 0.1 / max(|lambda|, |omega_d|))`` over
    the nominal poles (RK4 needs ``|lambda| step`` well below 2.8, also for the 10x gains
    and the filters), ``duration = 2 / min |rate|`` over the perturbed loops' predicted
    rates (two e-foldings of the slowest, within 0.05 .. 1 s).
    """
    if step is None:
        fast = max(float(np.max(np.abs(lm.closed_loop_poles()))), abs(lm.omega_d))
        step = min(1e-5, 0.1 / fast)
    cases = _cases(lm, ch, dm, rel, a_max=0.2 / step)
    if duration is None:
        slowest = min(abs(perturbed_rate(lm, c[4])) for c in cases)
        duration = min(1.0, max(0.05, 2.0 / max(slowest, 1e-12)))
    d0 = float(_distance(CHECK_X0[None], lm.omega_d)[0])
    out = []
    # batches of a fixed size (the last padded with F = I), so the flow compiles once
    size = 6
    for b in range(0, len(cases), size):
        batch = cases[b : b + size]
        ps = [c[4] for c in batch] + [Perturbation.identity()] * (size - len(batch))
        t, xs = perturbed_flows(scenario, ps, CHECK_X0, duration=duration, step=step,
                                n_samples=n_samples, spin=spin)  # fmt: skip
        for (margin, side, setting, unit, p, expected), x in zip(batch, xs, strict=False):
            dist = _distance(x, lm.omega_d)
            final = dist[-1] if np.isfinite(dist[-1]) else math.inf
            growth = float(final / d0)
            rate = _rate(t, dist, d0)
            stable = _verdict(dist, rate, growth)
            out.append(MarginCheck(margin, side, float(setting), unit, perturbed_rate(lm, p),
                                   rate, growth, stable, expected, t, dist))  # fmt: skip
        if progress is not None:
            progress(len(out), len(cases))
    return tuple(out)
