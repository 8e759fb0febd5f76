"""The closed-loop equilibria of eq:cle for a constant reference (the paper's Sec. eig).

With ``R_d = I``, ``omega_d = spin e3`` (body) and ``omega_d_dot = 0`` the closed loop eq:cld
is autonomous and has two families of solutions along which the errors vanish:

- desired: ``q = q_d = e3``, body ``omega = spin e3``, ``R(0) = exp(zeta S(e3))``;
- antipodal: ``q = -q_d = -e3``, body ``omega = -spin e3``,
  ``R(0) = exp(pi S(e1)) exp(zeta S(e3))``.

Neither is a fixed point on SO(3) x R^3: the body keeps spinning, ``R(t) = R(0) exp(t
S(omega))``, which is ``Rz(spin t) R(0)`` in both cases (the antipodal body spins about
``-e3`` while its ``e3`` points down, so the inertial spin is ``+spin`` about ``E3``). They are
relative equilibria of the symmetry ``R -> Rz(a) R`` (docs/design.md item 2); eq:cle lists them as
points ``(q_e, omega_e)`` because ``q`` and the body rate are constant along them.

Where the antipodal ``-omega_d e3`` comes from (eq:cle writes ``-omega_d``): ``e_omega = omega -
R^T R_d omega_d`` vanishes when ``omega = spin R^T e3 = spin R^T q_d``, and ``R^T e3 = -e3``
when ``q = -e3``. It reproduces the paper's printed antipodal eigen-structure.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit

import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav import so3
from pdav.errors import ParameterError
from pdav.model.arrays import GainArrays, gain_arrays
from pdav.model.params import Scenario
from pdav.model.reference import ReferenceState

__all__ = ["Equilibrium", "equilibrium", "constant_reference", "EQUILIBRIA"]

#: The two branches of eq:cle.
EQUILIBRIA = ("desired", "antipodal")

_E1 = jnp.array([1.0, 0.0, 0.0])
_E3 = jnp.array([0.0, 0.0, 1.0])


class Equilibrium(NamedTuple):
    """One point of eq:cle at ``t = 0`` with ``R_d = I``.

    ``R`` body->inertial, ``omega`` body rate (rad/s), ``q = R e3``, ``ref_state`` the constant
    reference (``R_d = I``, ``q_d = e3``, ``omega_d = spin e3``, zero rates), ``gains``.
    """

    R: Array
    omega: Array
    q: Array
    ref_state: ReferenceState
    gains: GainArrays

    @property
    def spin(self) -> float:
        """The reference spin ``omega_d`` (rad/s)."""
        return float(np.asarray(self.ref_state.omega_d)[2])  # NumPy: no JAX dispatch

    @property
    def which(self) -> str:
        """``"desired"`` if ``q = q_d``, ``"antipodal"`` if ``q = -q_d``."""
        return "desired" if float(np.dot(self.q, self.ref_state.q_d)) > 0.0 else "antipodal"

    @property
    def inertial_rate(self) -> float:
        """Rate (rad/s) at which the relative equilibrium turns about ``E3``: ``R(t) =
        Rz(inertial_rate t) R(0)``. Equals ``q . (R omega)``; it is ``spin`` on both branches."""
        return float(so3.dot(_E3, so3.matvec(self.R, self.omega)))

    @property
    def period(self) -> float:
        """One spin period ``2 pi / |spin|`` (s): after it ``R(t)`` returns to ``R(0)``."""
        if self.spin == 0.0:
            raise ParameterError("spin", 0.0, "the spin period is undefined for omega_d = 0")
        return 2.0 * math.pi / abs(self.spin)


def constant_reference(spin: float | Array) -> ReferenceState:
    """The reference of Sec. eig: ``R_d = I``, ``q_d = e3``, ``omega_d = spin e3``, zero rates.

    This is also what both reference kinds of :mod:`pdav.model.reference` give during a hold: the
    consistent kind spins ``R_d`` about ``e3``, but eq:cld sees ``R_d`` only through
    ``q_d`` and ``R_d omega_d = spin e3``, which it leaves unchanged.
    """
    z = jnp.zeros(3)
    return ReferenceState(R_d=jnp.eye(3), q_d=_E3, q_d_dot=z, omega_d=spin * _E3, omega_d_dot=z)


def equilibrium(
    scenario: Scenario,
    which: str = "desired",
    zeta: float = 0.0,
    spin: float | None = None,
) -> Equilibrium:
    """The equilibrium ``which`` of eq:cle for the scenario's gains, at ``t = 0``.

    ``zeta`` (rad) picks the member of the family (a rotation about the pointing axis);
    ``spin`` (rad/s) overrides the scenario's ``omega_d``.
    """
    if which not in EQUILIBRIA:
        raise ParameterError("equilibrium", which, "must be 'desired' or 'antipodal'")
    w = float(scenario.reference.spin if spin is None else spin)
    if not math.isfinite(w):
        raise ParameterError("spin", spin, "must be a finite number of rad/s")
    from pdav.model.params import MAX_SPIN, MIN_SPIN  # what float64 can compute (issue 11)

    if abs(w) > MAX_SPIN or 0.0 < abs(w) < MIN_SPIN:
        raise ParameterError("spin", w, f"must be 0 or of magnitude {MIN_SPIN:g} to {MAX_SPIN:g} rad/s")
    z = float(zeta)
    if not math.isfinite(z):
        raise ParameterError("zeta", zeta, "must be a finite angle in rad")
    R, omega, q, ref_state = _state(w, z, which == "antipodal")
    return Equilibrium(R=R, omega=omega, q=q, ref_state=ref_state, gains=gain_arrays(scenario.gains))


@jit
def _state(w: Array, z: Array, antipodal: Array) -> tuple[Array, Array, Array, ReferenceState]:
    """``(R(0), omega, q, reference)`` of :func:`equilibrium`, as one compiled call.

    Why compiled: op by op, these few arrays cost a JAX dispatch (and a first-use
    compilation) each, 0.3-0.6 s per process, more than ``pdav linearize`` computes. The
    values are bitwise those of the op-by-op arithmetic (checked for both branches).
    """
    rz = so3.expm_so3(z * _E3)
    # eq:cle: the desired element R = exp(zeta S(e3)), omega = spin e3; the antipodal one
    # R = exp(pi S(e1)) exp(zeta S(e3)), omega = -spin e3
    R = jnp.where(antipodal, so3.matmul(so3.expm_so3(math.pi * _E1), rz), rz)
    omega = jnp.where(antipodal, -w, w) * _E3
    return R, omega, R[:, 2], constant_reference(w)
