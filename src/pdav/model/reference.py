"""Minimum-snap PDAV references: ``q_d``, its rate, ``R_d``, ``omega_d`` and its rate.

A reference is a sequence of rest-to-rest rotations of the pointing frame about inertial
axes, each following the minimum-snap profile ``s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 -
20 tau^7`` (the 7th-order polynomial with zero rate, acceleration and jerk at both ends,
Mellinger & Kumar), then a hold. Segments follow one another, so at any time at most one
is moving; :func:`reference_state` picks it in O(1) instead of composing all of them.

Two kinds (DESIGN item 3):

- ``paper``: ``R_d = R_p(t)`` (the pointing rotation alone), ``omega_d = spin e3`` and
  ``omega_d_dot = 0``, the paper's literal text. ``omega_d`` is then not ``R_d``'s body
  rate, and the sliding variable is driven by ``R_d``'s rotation.
- ``consistent``: ``R_d = R_p(t) Rz(psi_d(t))`` with ``psi_d`` chosen so that ``e3 .
  omega_d = spin``; ``omega_d`` is ``R_d``'s true body rate and ``omega_d_dot`` its rate,
  so ``ds/dt = -gamma s`` holds exactly along the closed loop.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav import so3
from pdav.model.params import Reference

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
    """Minimum-snap profile and its first two derivatives in ``tau``, ``tau`` clipped to [0, 1]."""
    t = jnp.clip(tau, 0.0, 1.0)
    u = 1.0 - t
    s = t**4 * (35.0 - 84.0 * t + 70.0 * t**2 - 20.0 * t**3)
    ds = 140.0 * t**3 * u**3
    dds = 420.0 * t**2 * u**2 * (1.0 - 2.0 * t)
    return s, ds, dds


def reference_arrays(ref: Reference) -> ReferenceArrays:
    """Precompute the per-segment constants of ``ref`` (in NumPy, once)."""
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
        r = np.asarray(so3.expm_so3(jnp.asarray(axes[k] * angles[k]))) @ r
    return ReferenceArrays(
        axes=jnp.asarray(axes),
        angles=jnp.asarray(angles),
        t0=jnp.asarray(t0),
        durations=jnp.asarray(durations),
        r_start=jnp.asarray(np.array(r_start)),
        c=jnp.asarray(c),
        psi_before=jnp.asarray(psi_before),
        spin=jnp.asarray(float(ref.spin)),
        consistent=jnp.asarray(1.0 if ref.kind == "consistent" else 0.0),
    )


def reference_state(ra: ReferenceArrays, t: Array) -> ReferenceState:
    """Evaluate the reference at time ``t`` (s); works for negative ``t`` and past the end."""
    k = jnp.clip(jnp.sum(t >= ra.t0) - 1, 0, ra.t0.shape[0] - 1)
    axis, angle, dur = ra.axes[k], ra.angles[k], ra.durations[k]
    s, ds, dds = min_snap((t - ra.t0[k]) / dur)
    theta = angle * s
    theta_dot = angle * ds / dur
    theta_ddot = angle * dds / (dur * dur)
    r_p = so3.matmul(so3.expm_so3(axis * theta), ra.r_start[k])
    q_d = r_p[:, 2]
    w_in = theta_dot * axis  # inertial rate of the pointing frame
    a_in = theta_ddot * axis
    q_d_dot = so3.cross(w_in, q_d)

    # consistent kind: R_d = R_p Rz(psi), psi_dot = spin - c_k theta_dot
    psi = ra.consistent * (ra.spin * t - ra.psi_before[k] - ra.c[k] * theta)
    psi_dot = ra.spin - ra.c[k] * theta_dot
    psi_ddot = -ra.c[k] * theta_ddot
    r_d = so3.matmul(r_p, so3.rot_z(psi))
    w_total = w_in + psi_dot * q_d
    w_total_dot = a_in + psi_ddot * q_d + psi_dot * q_d_dot
    e3 = jnp.array([0.0, 0.0, 1.0])
    omega_c = so3.matTvec(r_d, w_total)
    omega_dot_c = so3.matTvec(r_d, w_total_dot)  # d/dt(R_d^T w) = R_d^T w_dot here
    cons = ra.consistent
    omega_d = cons * omega_c + (1.0 - cons) * ra.spin * e3
    omega_d_dot = cons * omega_dot_c
    return ReferenceState(r_d, q_d, q_d_dot, omega_d, omega_d_dot)
