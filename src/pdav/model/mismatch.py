"""Model mismatch: how the controller's plant model differs from the true plant.

:class:`Mismatch` states it in three numbers (see :mod:`pdav.analysis.tracking.torque_lines` for
the torque lines it produces):

- ``inertia_error`` ``e``: ``J_model = (1 + e) J_asym`` (a relative error of every moment);
- ``asymmetry_error`` ``a``: the model's in-plane asymmetry ``kappa_model = (1 + a) kappa``,
  ``kappa = (J11 - J22)/2 + i J12``; ``a = -1`` is a controller that believes the body is
  axisymmetric about ``e3`` (the in-plane mean ``(J11 + J22)/2`` is kept);
- ``arm_offset`` (m): the model puts the centre of mass at ``(d + offset) e3``.

In a scenario file: a ``[mismatch]`` section with these keys builds ``[controller_model]`` from
``[plant]`` (the two sections cannot be combined).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pdav.errors import ParameterError
from pdav.model.params import Plant, Scenario

__all__ = ["Mismatch", "model_plant", "apply_mismatch", "inplane_asymmetry"]


@dataclass(frozen=True)
class Mismatch:
    """How the controller's model differs from the true plant (all zero: a perfect model).

    Attributes:
        inertia_error: relative error of the model's inertia, ``J_model = (1 + e) J``.
        asymmetry_error: relative error of the model's in-plane asymmetry ``kappa``;
            ``-1`` means the model is axisymmetric about ``e3``.
        arm_offset: error of the model's centre-of-mass position along ``e3`` (m).
    """

    inertia_error: float = 0.0
    asymmetry_error: float = 0.0
    arm_offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("inertia_error", "asymmetry_error", "arm_offset"):
            v = getattr(self, name)
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise ParameterError(name, v, "must be a real number") from None
            if not math.isfinite(f):
                raise ParameterError(name, v, "must be finite")
            object.__setattr__(self, name, f)
        if self.inertia_error <= -1.0:
            raise ParameterError("inertia_error", self.inertia_error, "must be above -1 (J_model = (1+e) J)")

    @property
    def is_zero(self) -> bool:
        return self.inertia_error == 0.0 and self.asymmetry_error == 0.0 and self.arm_offset == 0.0


def inplane_asymmetry(J: np.ndarray) -> tuple[float, complex, float]:
    """``(Jbar, kappa, J33)``: the in-plane mean ``(J11+J22)/2``, ``kappa = (J11-J22)/2 + i J12``
    and the axial moment (kg m^2), the decomposition ``J v = Jbar v + kappa conj(v)`` in-plane."""
    J = np.asarray(J, dtype=float)
    return 0.5 * (J[0, 0] + J[1, 1]), complex(0.5 * (J[0, 0] - J[1, 1]), J[0, 1]), float(J[2, 2])


def model_plant(plant: Plant, mismatch: Mismatch) -> Plant:
    """The controller's model: ``plant`` with ``mismatch`` applied (validated like any Plant)."""
    J = np.array(plant.inertia, dtype=float)
    jbar, kappa, _ = inplane_asymmetry(J)
    k = (1.0 + mismatch.asymmetry_error) * kappa
    J[0, 0], J[1, 1], J[0, 1], J[1, 0] = jbar + k.real, jbar - k.real, k.imag, k.imag
    J *= 1.0 + mismatch.inertia_error
    try:
        return dataclasses.replace(plant, inertia=tuple(map(tuple, J)), arm=plant.arm + mismatch.arm_offset)
    except ParameterError as e:
        raise ParameterError(
            "mismatch",
            mismatch,
            f"gives an invalid model inertia ({e.rule}); keep |1 + asymmetry_error| |kappa| below "
            "the in-plane mean (J11 + J22)/2 and inertia_error above -1",
        ) from None


def apply_mismatch(sc: Scenario, mismatch: Mismatch) -> Scenario:
    """``sc`` with ``controller_model`` = the true plant with ``mismatch`` applied."""
    return dataclasses.replace(
        sc, controller_model=None if mismatch.is_zero else model_plant(sc.plant, mismatch)
    )
