"""The PDAV loop at the desired equilibrium, broken at the plant input: the five states the
margins are taken of (semantics: :mod:`pdav.analysis.robustness.margins`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np

from pdav.analysis.linear.linear_model import broken_loop
from pdav.errors import ParameterError
from pdav.model.equilibria import equilibrium
from pdav.model.params import Scenario

__all__ = ["LoopModel", "loop_model"]

#: The broken loop's channels: the body torque components.
CHANNELS = ("u1", "u2", "u3")
#: The five states the loop sees (``eta_3`` removed: the loop neither sees nor acts on it,
#: see :mod:`pdav.analysis.robustness.margins`); ``_KEEP`` their rows in the body chart.
REDUCED_STATES = ("eta1", "eta2", "dw1", "dw2", "dw3")
_KEEP = (0, 1, 3, 4, 5)


# --------------------------------------------------------------------------------------
# The loop model
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LoopModel:
    """Plant ``(A_p, B_p)`` and controller gain ``K`` on the five reduced body states.

    Units: ``A_p`` 1/s and 1/s^2 blocks, ``B_p`` rad/s^2 per N m, ``K`` N m per rad and
    per rad/s. ``u_eq`` the torque at the equilibrium (N m, body).
    """

    A_p: np.ndarray
    B_p: np.ndarray
    K: np.ndarray
    u_eq: np.ndarray
    omega_d: float
    gains: tuple[float, float, float]
    states: tuple[str, ...] = REDUCED_STATES

    def loop(self):
        """``L(s) = -K (sI - A_p)^-1 B_p`` as a ``control.StateSpace`` (3 in, 3 out)."""
        import control

        return control.ss(self.A_p, self.B_p, -self.K, np.zeros((3, 3)), states=list(self.states),
                          inputs=list(CHANNELS), outputs=[c + "_fb" for c in CHANNELS], name="L")  # fmt: skip

    def channel_loop(self, i: int):
        """SISO loop of channel ``i`` broken, the other two closed (``control.StateSpace``)."""
        import control

        o = [j for j in range(3) if j != i]
        a = self.A_p + self.B_p[:, o] @ self.K[o, :]
        return control.ss(a, self.B_p[:, [i]], -self.K[[i], :], 0.0, name=f"L_{CHANNELS[i]}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: matrices as nested lists, the state names, spin and gains."""
        return {
            "A_p": self.A_p.tolist(), "B_p": self.B_p.tolist(), "K": self.K.tolist(),
            "u_eq": self.u_eq.tolist(), "states": list(self.states), "omega_d": self.omega_d,
            "gains": dict(zip(("Lambda", "eta", "gamma"), self.gains, strict=True)),
        }  # fmt: skip

    def closed_loop_poles(self, gains: np.ndarray | None = None) -> np.ndarray:
        """Poles (1/s) of ``A_p + B_p diag(gains) K`` (nominal: ``gains = 1``)."""
        k = np.ones(3) if gains is None else np.asarray(gains, dtype=float)
        return np.linalg.eigvals(self.A_p + self.B_p @ np.diag(k) @ self.K)


def loop_model(scenario: Scenario, *, spin: float | None = None) -> LoopModel:
    """The broken loop at the scenario's desired equilibrium (body chart, reduced).

    Only the desired equilibrium has margins: the antipodal one is unstable in closed loop
    (exponents ``+(Lambda+2)/eta``), and a margin measures the distance to instability.
    """
    eq = equilibrium(scenario, "desired", spin=spin)
    bl = broken_loop(eq, scenario, "body")
    k = np.ix_(_KEEP, _KEEP)
    # the symmetry: the eta_3 columns are zero (to rounding) in the plant and the controller
    scale_a, scale_k = np.max(np.abs(bl.A_p)), np.max(np.abs(bl.K))
    if np.max(np.abs(bl.A_p[:, 2])) > 1e-9 * scale_a or np.max(np.abs(bl.K[:, 2])) > 1e-9 * scale_k:
        raise ParameterError("scenario", "plant", "the loop is not symmetric about the pointing axis")
    g = eq.gains
    return LoopModel(
        A_p=bl.A_p[k], B_p=bl.B_p[list(_KEEP)], K=bl.K[:, list(_KEEP)], u_eq=bl.u_eq,
        omega_d=eq.spin, gains=(float(g.Lambda), float(g.eta), float(g.gamma)),
    )  # fmt: skip
