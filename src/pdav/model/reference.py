"""Minimum-snap PDAV references: ``q_d``, its rate, ``R_d``, ``omega_d`` and its rate.

A reference is a sequence of rest-to-rest rotations of the pointing frame about inertial
axes, each following the minimum-snap profile ``s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 -
20 tau^7`` (the 7th-order polynomial with zero rate, acceleration and jerk at both ends,
Mellinger & Kumar), then a hold. Segments follow one another, so at any time at most one
is moving; :func:`reference_state` picks it in O(1) instead of composing all of them.

Two kinds (docs/design.md item 3):

- ``paper``: ``R_d = R_p(t)`` (the pointing rotation alone), ``omega_d = spin e3`` and
  ``omega_d_dot = 0``, the paper's literal text. ``omega_d`` is then not ``R_d``'s body
  rate, and the sliding variable is driven by ``R_d``'s rotation.
- ``consistent``: ``R_d = R_p(t) Rz(psi_d(t))`` with ``psi_d`` chosen so that ``e3 .
  omega_d = spin``; ``omega_d`` is ``R_d``'s true body rate and ``omega_d_dot`` its rate,
  so ``ds/dt = -gamma s`` holds exactly along the closed loop.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from pdav import so3_array
from pdav.model.params import Reference

if TYPE_CHECKING:  # JAX is imported where it is used: the NumPy path (xp=np) loads none
    import pdav._jax  # noqa: F401

    from jax import Array

__all__ = ["ReferenceArrays", "ReferenceState", "reference_arrays", "reference_state", "min_snap"]


class ReferenceArrays(NamedTuple):
    """The reference as plain arrays (a JAX pytree), built by :func:`reference_arrays`."""

    axes: Array  # (K, 3) unit inertial axes
    angles: Array  # (K,) rad
    t0: Array  # (K,) segment start times, s
    durations: Array  # (K,) s
    r_start: Array  # (K, 3, 3) pointing rotation at each segment's start
    c: Array  # (K,) E_k . q_d at the start of segment k (constant during it)
    psi_before: Array  # (K,) sum_{j<k} c_j angle_j
    spin: Array  # () rad/s
    consistent: Array  # () 1.0 for the consistent kind, 0.0 for the paper's


class ReferenceState(NamedTuple):
    """Reference quantities at one time: the inputs of the control law eq:u."""

    R_d: Array  # (3, 3)
    q_d: Array  # (3,)
    q_d_dot: Array  # (3,) 1/s
    omega_d: Array  # (3,) body, rad/s
    omega_d_dot: Array  # (3,) body, rad/s^2


def min_snap(tau: Array) -> tuple[Array, Array, Array]:
    """Minimum-snap profile and its first two derivatives in ``tau``, ``tau`` clipped to [0, 1]
    (:func:`pdav.model.equations.min_snap`)."""
    import pdav._jax  # noqa: F401  (float64 before any JAX use)

    import jax.numpy as jnp

    from pdav.model.backends import jax_backend

    return jax_backend().min_snap(jnp.asarray(tau, dtype=float))


def reference_arrays(ref: Reference, xp: Any = None) -> ReferenceArrays:
    """Precompute the per-segment constants of ``ref`` (in NumPy, once).

    The fields are JAX arrays, or NumPy arrays for ``xp=numpy`` (no JAX is imported then;
    the values are the same, computed in NumPy either way).
    """
    segs = ref.segments
    if not segs:  # a pure hold: one zero-angle segment keeps the arrays non-empty
        axes = np.array([[1.0, 0.0, 0.0]])
        angles = np.zeros(1)
        durations = np.ones(1)
    else:
        axes = np.array([s.unit_axis for s in segs])
        angles = np.deg2rad([s.angle_deg for s in segs])
        durations = np.array([s.duration for s in segs])
    t0 = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    r = np.eye(3)
    r_start, c, psi_before = [], [], []
    acc = 0.0
    for k in range(len(angles)):
        r_start.append(r)
        ck = float(axes[k] @ (r @ np.array([0.0, 0.0, 1.0])))
        c.append(ck)
        psi_before.append(acc)
        acc += ck * angles[k]
        r = so3_array.expm_so3(axes[k] * angles[k]) @ r
    if xp is None:
        import pdav._jax  # noqa: F401  (float64 before any JAX use)

        import jax.numpy as xp
    return ReferenceArrays(
        axes=xp.asarray(axes),
        angles=xp.asarray(angles),
        t0=xp.asarray(t0),
        durations=xp.asarray(durations),
        r_start=xp.asarray(np.array(r_start)),
        c=xp.asarray(c),
        psi_before=xp.asarray(psi_before),
        spin=xp.asarray(float(ref.spin)),
        consistent=xp.asarray(1.0 if ref.kind == "consistent" else 0.0),
    )


def reference_state(ra: ReferenceArrays, t: Array) -> ReferenceState:
    """Evaluate the reference at time ``t`` (s); works for negative ``t`` and past the end.

    The equations are :func:`pdav.model.equations.reference` (the one model source).
    """
    import pdav._jax  # noqa: F401  (float64 before any JAX use)

    import jax.numpy as jnp

    from pdav.model.backends import jax_backend
    from pdav.model.jax_tuples import flat_reference, from_mat, from_vec

    table, r_start = flat_reference(ra)
    t = jnp.asarray(t, dtype=table.dtype)
    r_d, q_d, q_d_dot, om_d, om_d_dot = jax_backend().reference(t, table, r_start)
    return ReferenceState(from_mat(r_d), from_vec(q_d), from_vec(q_d_dot), from_vec(om_d), from_vec(om_d_dot))
