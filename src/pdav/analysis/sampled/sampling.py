"""Linear stability of the sampled PDAV loop at the desired equilibrium (issue 14, issue 15 item 4).

The sampled loop (:mod:`pdav.integrate.sampled`) keeps the spinning equilibrium: there the
command is the constant body torque ``u_e`` (zero for the paper's plant), and a constant held
in the body is what the zero-order hold gives. The body turns ``omega_d T`` per sample, so
in inertial coordinates the one-sample map changes from sample to sample; in the body chart
``R = R_e(t) exp(S(eta))``, ``omega = omega_e + dw`` (:func:`pdav.analysis.linear.floquet.perturb`)
it does not, because the loop is invariant under ``R -> Rz(a) R`` (DESIGN item 7). The state
of the map at ``t_k`` is ``x = (eta, dw, buffer, z)``: the commands in flight (a delay of
``n T + f`` needs ``ceil(delay / T)`` of them) and the actuator lag (3 states, if any).

Two independent computations of its Jacobian ``M``:

1. :func:`exact_jacobian`: ``jax.jacfwd`` of the exact one-sample map, the true plant
   (:func:`pdav.model.plant.omega_dot`) integrated with RKMK4 under the held torque and the
   command from :func:`pdav.model.control.control_torque` at the sample (the same
   :func:`pdav.integrate.sampled.period_map` the simulation runs);
2. :func:`zoh_jacobian`: the zero-order-hold discretization (python-control
   ``sample_system(..., method="zoh")``, or the ``expm`` of ``[[A, B], [0, 0]]``) of the
   body-frame linear plant (:func:`body_plant_model`: eq:eom_1 differentiated, without the
   controller, the hold or the integrator), closed with the controller's gain ``K = du/dx``
   at the sample.

Linearizing the exact map and discretizing the linearized plant commute, so the two agree to
the integrator's error (about 1e-10). ``eta_3`` (a turn about the pointing axis) is mapped
to itself exactly, the neutral eigenvalue 1 of the symmetry: it is removed (row and column)
and the spectral radius of the rest decides stability. What does differ is a hold written
in the wrong frame: the frozen plant (eq:mat's chart, ``xi`` inertial, ``dw`` body, frozen
at ``t = 0``; closed by the same gain it is :func:`pdav.analysis.linear.floquet.full_A`) lacks the
chart's rotation ``-S(omega_e) eta``: it holds the torque in a frame that does not turn
with the body, which turns ``omega_d T`` per sample (0.7 rad at the paper's critical
rate). Its ZOH (:func:`frozen_zoh_jacobian`) gives a critical rate 3.7 times too high for
the paper; it is reported beside the others as the error of discretizing that model.

The actuator's rate limit and saturation are inactive at the equilibrium (zero rate, torque
``u_e`` inside the limit), so the linearization sees the lag only; noise and bias are off
(a bias moves the equilibrium). The gyro range is not modelled here:
:func:`pdav.model.implementation.implementation_warnings` flags a range below the spin.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from pdav.analysis.sampled.confirm import confirm_boundary, step_scenario
from pdav.analysis.sampled.critical import critical_sample_rate, max_delay, min_actuator_bandwidth
from pdav.analysis.sampled.sampled_map import (
    LoopPoint,
    controller_gain,
    exact_jacobian,
    exact_jacobian_fd,
    loop_point,
)
from pdav.analysis.sampled.zoh import (
    body_plant_model,
    frozen_zoh_jacobian,
    reduced,
    spectral_radius,
    symmetry_residual,
    zoh_jacobian,
)
from pdav.errors import ParameterError
from pdav.model.params import Scenario

__all__ = [
    "LoopPoint",
    "loop_point",
    "exact_jacobian",
    "exact_jacobian_fd",
    "body_plant_model",
    "controller_gain",
    "zoh_jacobian",
    "frozen_zoh_jacobian",
    "reduced",
    "spectral_radius",
    "critical_sample_rate",
    "max_delay",
    "min_actuator_bandwidth",
    "SamplingResult",
    "sampling_analysis",
    "SamplingSweep",
    "sampling_sweep",
    "step_scenario",
    "confirm_boundary",
    "symmetry_residual",
]

# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SamplingResult:
    """Linear stability of the sampled loop at one spin (rates in Hz, times in s).

    ``critical_sample_rate_hz`` by the exact map, ``critical_zoh_hz`` by python-control's
    ZOH of the body-frame model (the independent check) and ``critical_frozen_zoh_hz`` by
    the ZOH of the paper's frozen plant (a wrong model, shown for the difference), each with
    the scenario's delay and lag. At the scenario's ``sample_rate_hz`` (``None`` without an
    ``[implementation]`` section): ``spectral_radius``, ``stable``, the exact map's
    ``fd_rel_error`` (autodiff against central differences) and ``zoh_rel_error`` (exact
    against ZOH Jacobian), ``fixed_point_residual``. ``max_delay_s`` and
    ``min_actuator_bandwidth_hz`` with the others fixed (``None`` where not relevant).
    ``confirmed_below``/``confirmed_above``: a simulated 1-degree step diverges at 0.8x and
    converges at 1.2x the critical rate (:func:`confirm_boundary`; ``None``: not run).
    """

    spin: float
    critical_sample_rate_hz: float
    critical_zoh_hz: float
    critical_frozen_zoh_hz: float
    delay_s: float
    bandwidth_hz: float | None
    sample_rate_hz: float | None
    spectral_radius: float | None
    stable: bool | None
    fd_rel_error: float | None
    zoh_rel_error: float | None
    fixed_point_residual: float | None
    max_delay_s: float | None
    min_actuator_bandwidth_hz: float | None
    continuous_exponents: tuple[float, float]
    nutation_hz: float
    confirmed_below: bool | None = None
    confirmed_above: bool | None = None
    warnings: tuple[str, ...] = ()

    @property
    def zoh_agreement(self) -> float:
        """Relative difference of the exact and the ZOH critical rates."""
        return abs(self.critical_sample_rate_hz - self.critical_zoh_hz) / self.critical_zoh_hz

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["zoh_agreement"] = self.zoh_agreement
        d["warnings"] = list(self.warnings)
        d["continuous_exponents"] = list(self.continuous_exponents)
        return d


def _nutation_hz(sc: Scenario, spin: float) -> float:
    from pdav.analysis.linear.frequency import nutation_estimate

    return float(nutation_estimate(sc, spin).nutation_hz)


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """``max |a - b| / max |b|`` with the state scaled to ``(eta, dw / spin, ...)``."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _scaled(M: np.ndarray, spin: float, u_scale: float) -> np.ndarray:
    s = np.ones(M.shape[0])
    s[3:6] = max(abs(spin), 1.0)
    s[6:] = u_scale
    return M * s[None, :] / s[:, None]


def sampling_analysis(
    sc: Scenario,
    spin: float | None = None,
    *,
    check: bool = True,
    confirm: bool = True,
    critical: tuple[float, float, float] | None = None,
) -> SamplingResult:
    """Everything ``pdav sampling`` reports for the scenario at ``spin`` (rad/s).

    The critical rates are computed with the scenario's delay and lag (none by default),
    unless ``critical`` gives them (Hz: exact, ZOH, frozen ZOH; e.g. from a
    :func:`sampling_sweep` entry at this spin, the same computation). With ``check``, the
    exact Jacobian at the scenario's rate is compared with central differences and with the
    ZOH Jacobian; with ``confirm``, the critical rate is checked by simulation on both sides
    (:func:`confirm_boundary`).
    """
    from pdav.model.implementation import implementation_warnings

    w = float(sc.reference.spin if spin is None else spin)
    impl = sc.implementation
    fs0 = impl.sample_rate if impl is not None else 1.0
    base = loop_point(sc, spin=w, sample_rate=fs0)
    g = sc.gains
    if critical is None:
        critical = (
            critical_sample_rate(base, "exact"),
            critical_sample_rate(base, "control"),
            critical_sample_rate(base, "frozen"),
        )
    crit, crit_zoh, crit_frozen = critical
    rad = stable = fd_err = zoh_err = resid = dmax = bwmin = None
    if impl is not None:
        M, resid = exact_jacobian(base)
        rad = spectral_radius(M)
        stable = bool(rad < 1.0)
        if check:
            uscale = 1.0 / float(np.max(np.abs(controller_gain(base))))
            Ms = _scaled(M, w, 1.0 / uscale)
            fd_err = _rel_err(_scaled(exact_jacobian_fd(base), w, 1.0 / uscale), Ms)
            zoh_err = _rel_err(_scaled(zoh_jacobian(base, "control"), w, 1.0 / uscale), Ms)
        dmax = max_delay(base)
        if base.bandwidth_hz is not None:
            bwmin = min_actuator_bandwidth(base)
    below = above = None
    if confirm and crit > 0.0 and math.isfinite(crit):
        below, above = confirm_boundary(base, crit)
    return SamplingResult(
        spin=w,
        critical_sample_rate_hz=crit,
        critical_zoh_hz=crit_zoh,
        critical_frozen_zoh_hz=crit_frozen,
        delay_s=base.delay,
        bandwidth_hz=base.bandwidth_hz,
        sample_rate_hz=None if impl is None else impl.sample_rate,
        spectral_radius=rad,
        stable=stable,
        fd_rel_error=fd_err,
        zoh_rel_error=zoh_err,
        fixed_point_residual=resid,
        max_delay_s=dmax,
        min_actuator_bandwidth_hz=bwmin,
        continuous_exponents=(-g.Lambda / g.eta, -g.gamma),
        nutation_hz=_nutation_hz(sc, w),
        confirmed_below=below,
        confirmed_above=above,
        warnings=tuple(implementation_warnings(sc)),
    )


@dataclass(frozen=True)
class SamplingSweep:
    """Critical ZOH rate against the spin (Hz against rad/s), with the ZOH check, the
    frozen-model ZOH, the nutation estimate (Hz) and the continuous exponents (1/s)."""

    spins: np.ndarray
    critical_hz: np.ndarray
    critical_zoh_hz: np.ndarray
    critical_frozen_zoh_hz: np.ndarray
    nutation_hz: np.ndarray
    continuous_exponents: tuple[float, float]
    delay_s: float
    bandwidth_hz: float | None
    confirmed_below: np.ndarray | None = None
    confirmed_above: np.ndarray | None = None

    @property
    def has_boundary(self) -> np.ndarray:
        """Where a critical rate exists (finite and positive; NaN: unstable at every rate
        scanned, 0: stable at every one), per spin."""
        c = self.critical_hz
        return np.isfinite(c) & (c > 0.0)

    @property
    def confirmed(self) -> bool | None:
        """Whether every boundary that exists was confirmed on both sides (``None``: not run,
        or no spin has a boundary to confirm)."""
        b, below, above = self.has_boundary, self.confirmed_below, self.confirmed_above
        if below is None or above is None or not b.any():
            return None
        return bool(np.all(below[b]) and np.all(above[b]))

    def to_dict(self) -> dict:
        return {
            "omega_d": self.spins,
            "confirmed_below": self.confirmed_below,
            "confirmed_above": self.confirmed_above,
            "confirmed": self.confirmed,
            "critical_sample_rate_hz": self.critical_hz,
            "critical_zoh_hz": self.critical_zoh_hz,
            "critical_frozen_zoh_hz": self.critical_frozen_zoh_hz,
            "nutation_hz": self.nutation_hz,
            "continuous_exponents": list(self.continuous_exponents),
            "delay_s": self.delay_s,
            "bandwidth_hz": self.bandwidth_hz,
        }

    def to_xarray(self) -> xr.Dataset:
        return xr.Dataset(
            {
                "critical_sample_rate_hz": (("omega_d",), self.critical_hz),
                "critical_zoh_hz": (("omega_d",), self.critical_zoh_hz),
                "critical_frozen_zoh_hz": (("omega_d",), self.critical_frozen_zoh_hz),
                "nutation_hz": (("omega_d",), self.nutation_hz),
            },
            coords={"omega_d": self.spins},
            attrs={
                "exponent_sliding": self.continuous_exponents[0],
                "exponent_gamma": self.continuous_exponents[1],
                "delay_s": self.delay_s,
                "bandwidth_hz": -1.0 if self.bandwidth_hz is None else self.bandwidth_hz,
            },
        )


def sampling_sweep(
    sc: Scenario,
    spins: Sequence[float],
    *,
    confirm: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> SamplingSweep:
    """:func:`critical_sample_rate` (exact, ZOH, frozen ZOH) at every spin (rad/s); with
    ``confirm``, each boundary is checked by simulation (:func:`confirm_boundary`)."""
    try:
        w = np.asarray(list(spins), dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("spins", spins, "must be a list of spins in rad/s") from None
    if (
        isinstance(spins, (str, bytes))
        or w.ndim != 1
        or w.size == 0
        or not np.all(np.isfinite(w))
        or np.any(w == 0.0)
    ):
        raise ParameterError("spins", list(spins), "must be a non-empty list of finite, nonzero rates")
    fs0 = sc.implementation.sample_rate if sc.implementation is not None else 1.0
    out = np.zeros((4, w.size))
    conf = np.zeros((2, w.size), dtype=bool)
    for k, s in enumerate(w):
        pt = loop_point(sc, spin=float(s), sample_rate=fs0)
        out[0, k] = critical_sample_rate(pt, "exact")
        out[1, k] = critical_sample_rate(pt, "control")
        out[2, k] = critical_sample_rate(pt, "frozen")
        out[3, k] = _nutation_hz(sc, float(s))
        if confirm and out[0, k] > 0.0 and math.isfinite(out[0, k]):
            conf[:, k] = confirm_boundary(pt, float(out[0, k]))
        if progress is not None:
            progress(k + 1, w.size)
    g = sc.gains
    pt = loop_point(sc, spin=float(w[0]), sample_rate=fs0)
    return SamplingSweep(
        w, out[0], out[1], out[2], out[3], (-g.Lambda / g.eta, -g.gamma), pt.delay, pt.bandwidth_hz,
        conf[0] if confirm else None, conf[1] if confirm else None,
    )  # fmt: skip
