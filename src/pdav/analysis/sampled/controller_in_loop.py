"""Software in the loop: the C export flown in the sampled loop beside pdav's own law (issue 23).

:func:`controller_in_loop` runs the scenario's sampled loop twice, with the same plant,
hardware, noise and steps: once with eq:u from the model source (double precision, what
every pdav analysis describes) and once with the compiled C export (``c``: double, ``c32``:
float arithmetic throughout) called at every sample. The differences of the trajectories
are the proof that the code on the vehicle is the controller pdav analysed; for ``c32`` the
figures side by side say whether single precision is enough for this vehicle.

"Single precision suffices" (:attr:`ControllerInLoop.single_precision_suffices`) means:
the float loop does not diverge, and its maximum pointing error and maximum spin error are
each within 10 % of the double loop's, or within the resolution float has at the scenario's
spin (``16 eps_float |omega_d|``, about 2e-3 rad/s at 1000 rad/s): what a float controller
changes is then below what an engineer reads off these figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pdav.analysis.sampled.sampled_summary import SampledSummary, sampled_summary
from pdav.errors import ParameterError
from pdav.model.params import Scenario

__all__ = ["ControllerInLoop", "controller_in_loop", "SUFFICES_RELATIVE"]

#: The relative change of a figure below which a float controller is said to suffice.
SUFFICES_RELATIVE = 0.1
#: float32's machine epsilon.
EPS_FLOAT = float(np.finfo(np.float32).eps)


@dataclass(frozen=True)
class ControllerInLoop:
    """The sampled loop with the C export (``exported``) and with pdav's law (``model``).

    ``max_rotation_difference``: largest entry of ``R_c - R_pdav`` over the samples;
    ``max_omega_difference`` (rad/s) and ``max_command_difference`` (N m): largest entries of
    the body-rate and command differences; ``relative_differences``: of the summary figures
    (``|c - pdav| / |pdav|``); ``single_precision_suffices``: for ``c32`` (see the module
    docstring), ``None`` for ``c``.
    """

    controller: str
    exported: SampledSummary
    model: SampledSummary
    max_rotation_difference: float
    max_omega_difference: float
    max_command_difference: float
    relative_differences: dict[str, float]
    single_precision_suffices: bool | None

    def to_dict(self) -> dict:
        return {
            "controller": self.controller,
            "exported": self.exported.to_dict(),
            "model": self.model.to_dict(),
            "max_rotation_difference": self.max_rotation_difference,
            "max_omega_difference": self.max_omega_difference,
            "max_command_difference": self.max_command_difference,
            "relative_differences": dict(self.relative_differences),
            "single_precision_suffices": self.single_precision_suffices,
        }


_FIGURES = ("max_pointing_error_percent", "final_pointing_error_percent", "max_spin_error", "max_torque")


def _max_abs(a: np.ndarray, b: np.ndarray) -> float:
    d = np.abs(np.asarray(a) - np.asarray(b))
    if not np.all(np.isfinite(d)):
        return math.inf
    return float(d.max()) if d.size else 0.0


def _relative(a: float, b: float) -> float:
    if a == b:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(a - b) / abs(b) if b != 0.0 else math.inf


def controller_in_loop(sc: Scenario, controller: str = "c") -> ControllerInLoop:
    """Fly ``sc``'s sampled loop with its C export (``"c"`` or ``"c32"``) and with pdav's law.

    Needs ``[implementation]`` (the loop's sample rate) and a C compiler
    (:class:`pdav.integrate.c_controller.CompilerError` otherwise).
    """
    from pdav.integrate.sampled_loop import simulate_sampled

    if controller not in ("c", "c32"):
        raise ParameterError("controller", controller, "must be 'c' (double) or 'c32' (float)")
    if sc.implementation is None:
        raise ParameterError(
            "[implementation]", None,
            "the C controller flies the sampled loop: add the section with its sample_rate (Hz)",
        )  # fmt: skip
    exported = simulate_sampled(sc, controller=controller)
    model = simulate_sampled(sc)
    s_c, s_m = sampled_summary(exported), sampled_summary(model)
    rel = {k: _relative(getattr(s_c, k), getattr(s_m, k)) for k in _FIGURES}
    suffices = None
    if controller == "c32":
        spin_floor = 16.0 * EPS_FLOAT * abs(sc.reference.spin)
        point_ok = rel["max_pointing_error_percent"] <= SUFFICES_RELATIVE
        spin_ok = (
            rel["max_spin_error"] <= SUFFICES_RELATIVE
            or abs(s_c.max_spin_error - s_m.max_spin_error) <= spin_floor
        )
        suffices = bool(not s_c.diverged and point_ok and spin_ok)
    return ControllerInLoop(
        controller=controller,
        exported=s_c,
        model=s_m,
        max_rotation_difference=_max_abs(exported.R, model.R),
        max_omega_difference=_max_abs(exported.omega, model.omega),
        max_command_difference=_max_abs(exported.u, model.u),
        relative_differences=rel,
        single_precision_suffices=suffices,
    )
