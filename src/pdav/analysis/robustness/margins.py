"""Stability margins of the PDAV loop broken at the plant input (issue 15 item 3).

The loop (docs/linear_models.md, Sec. 3). At the desired equilibrium, in the co-rotating
body chart of :func:`pdav.analysis.linear.linear_model.broken_loop`, the plant eq:eom with the
torque as its input is ``x_dot = A_p x + B_p u`` and the control law eq:u, which has no
state of its own, is the static state feedback ``u = K x``; both come from ``jax.jacfwd``
of pdav's plant and control law. Broken at the plant input the loop transfer is

    ``L(s) = -K (s I - A_p)^-1 B_p``   (3x3, torque in -> torque out, N m / N m)

in python-control's negative-feedback convention (``I + L`` singular <=> a closed-loop
pole). The state ``eta_3`` (a turn about the pointing axis) is removed first: its columns
in ``A_p`` and ``K`` vanish by the symmetry ``R -> Rz(a) R`` (the loop neither sees nor
acts on it), so it carries the closed loop's zero exponent at every gain; the margins are
those of the remaining five states, whose closed-loop poles are ``-Lambda/eta`` x2 and
``-gamma`` x3.

- Per channel ``i`` (loop ``i`` broken, the others closed): gain and phase margins by
  ``control.stability_margins``, the exact range of a real gain on ``u_i`` that keeps the
  five poles in the left half plane (root-finding on the eigenvalues, an independent
  check), the delay margin ``PM / w_c``, and the SISO disk margin ``control.disk_margins``.
- Multi-loop disk margin (skew 0, simultaneous independent perturbations of all three
  channels): ``alpha = 1 / max_w mu(S(jw) - I/2)``, ``S = (I + L)^-1``. python-control's
  ``disk_margins`` needs slycot (not a dependency) for MIMO loops, so ``mu`` is computed
  here once: its D-scaled upper bound ``min_D sigma_max(D M D^-1)``, which equals ``mu``
  for three complex scalar blocks; checked against a brute-force scan, ``mu = max_U rho(M
  U)`` over diagonal unitary ``U``, and against the unstructured bound ``sigma_max``.
- Every margin is confirmed by a nonlinear simulation of pdav's plant and control law
  (:func:`check_margins`): the torque deviation ``u - u_eq`` passes through a perturbation
  ``F(s)`` (a real gain, a first-order all-pass for phase, the worst-case disk
  perturbation) set just inside and just outside the margin, and the distance from the
  equilibrium converges or diverges at the rate the linear model predicts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np

from pdav.analysis.robustness.channel_margins import (
    ChannelMargin,
    channel_margins,
)
from pdav.analysis.robustness.disk_margin import (
    DiskMargin,
    disk_margin,
    mu_brute_force,
    mu_upper,
)
from pdav.analysis.robustness.loop_model import CHANNELS, REDUCED_STATES, LoopModel, loop_model
from pdav.analysis.robustness.margin_check import (
    CHECK_X0,
    MarginCheck,
    check_margins,
)
from pdav.analysis.robustness.perturbations import (
    Perturbation,
    perturbed_flow,
    perturbed_flows,
    perturbed_rate,
)
from pdav.errors import ParameterError
from pdav.model.params import Scenario

__all__ = [
    "CHANNELS",
    "REDUCED_STATES",
    "CHECK_X0",
    "LoopModel",
    "loop_model",
    "ChannelMargin",
    "DiskMargin",
    "Perturbation",
    "MarginCheck",
    "Margins",
    "channel_margins",
    "disk_margin",
    "mu_upper",
    "mu_brute_force",
    "perturbed_rate",
    "perturbed_flow",
    "perturbed_flows",
    "check_margins",
    "margins",
]


# --------------------------------------------------------------------------------------
# The whole study
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Margins:
    """Margins at the plant input of the desired equilibrium, with their nonlinear checks.

    ``omega`` (rad/s) the frequency grid; ``loop_response`` (3, n) ``L_i(jw)`` of each
    channel loop (others closed); ``channels``, ``disk``, ``checks`` as their classes say;
    ``nominal_poles`` the five closed-loop poles of the reduced loop (1/s).
    """

    omega_d: float
    gains: tuple[float, float, float]
    channels: tuple[ChannelMargin, ...]
    disk: DiskMargin
    checks: tuple[MarginCheck, ...]
    nominal_poles: np.ndarray
    omega: np.ndarray = field(repr=False)
    loop_response: np.ndarray = field(repr=False)

    @property
    def all_confirmed(self) -> bool:
        return all(c.confirmed for c in self.checks)

    def to_dict(self) -> dict[str, Any]:
        return {
            "equilibrium": "desired",
            "frame": "body",
            "break_point": "plant input (torque u, N m, body)",
            "omega_d": self.omega_d,
            "gains": dict(zip(("Lambda", "eta", "gamma"), self.gains, strict=True)),
            "nominal_poles": [[float(z.real), float(z.imag)] for z in self.nominal_poles],
            "channels": [c.to_dict() for c in self.channels],
            "disk": self.disk.to_dict(),
            "checks": [c.to_dict() for c in self.checks],
            "all_confirmed": self.all_confirmed,
        }

    def to_xarray(self):
        """Frequency responses, disk margin and the checks' distances as a Dataset."""
        import xarray as xr

        ds = xr.Dataset(
            {
                "L_re": (("channel", "omega"), self.loop_response.real),
                "L_im": (("channel", "omega"), self.loop_response.imag),
                "disk_alpha": (("omega",), self.disk.alpha_of_omega),
            },
            coords={"channel": list(CHANNELS), "omega": self.omega},
            attrs={
                "omega_d": self.omega_d,
                "Lambda": self.gains[0],
                "eta": self.gains[1],
                "gamma": self.gains[2],
                "disk_margin": self.disk.alpha,
            },  # fmt: skip
        )
        if self.checks:
            labels = [f"{c.margin} ({c.side})" for c in self.checks]
            ds["check_distance"] = (("check", "t"), np.array([c.distance for c in self.checks]))
            ds = ds.assign_coords(check=labels, t=self.checks[0].t)
            ds["check_linear_rate"] = (("check",), np.array([c.linear_rate for c in self.checks]))
            ds["check_stable"] = (("check",), np.array([c.stable for c in self.checks]))
        ds["omega"].attrs["units"] = "rad/s"
        return ds


def default_omega(lm: LoopModel, n: int = 400) -> np.ndarray:
    """Log grid from 1e-4 of the slowest to 1e3 of the fastest closed-loop rate (rad/s)."""
    lam = np.abs(lm.closed_loop_poles())
    lo, hi = max(float(np.min(lam)), 1e-6) * 1e-4, max(float(np.max(lam)), abs(lm.omega_d)) * 1e3
    return np.logspace(math.log10(lo), math.log10(hi), n)


def margins(scenario: Scenario, *, spin: float | None = None, check: bool = True, progress=None) -> Margins:
    """Gain, phase and disk margins at the plant input, each confirmed by simulation.

    ``spin`` (rad/s) overrides the scenario's ``omega_d``; ``check=False`` skips the
    nonlinear runs; ``progress(done, total)`` is called after each run.
    """
    lm = loop_model(scenario, spin=spin)
    nominal = lm.closed_loop_poles()
    if not np.max(nominal.real) < 0.0:
        raise ParameterError("gains", scenario.gains, "the nominal loop is not stable: no margins")
    omega = default_omega(lm)
    ch = channel_margins(lm, omega)
    dm = disk_margin(lm, omega)
    checks = check_margins(scenario, lm, ch, dm, spin=spin, progress=progress) if check else ()
    resp = np.array([lm.channel_loop(i)(1j * omega).ravel() for i in range(3)])
    return Margins(lm.omega_d, lm.gains, ch, dm, checks, nominal, omega, resp)
