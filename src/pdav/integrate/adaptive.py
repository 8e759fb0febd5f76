"""Adaptive high-order reference solutions (diffrax Dopri8 with a PID step controller).

The attitude is integrated as the nine entries of ``R`` in ``R^9`` (``R_dot = R S(w)``),
which is not structure preserving; at the tight tolerances used for references the drift
from SO(3) stays near the tolerance and is reported. These solutions exist to check the
fixed-step Lie-group methods, not to replace them.
"""

from __future__ import annotations

from collections.abc import Callable

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit

import diffrax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from pdav import so3

__all__ = ["adaptive_flow"]


def adaptive_flow(
    field: Callable,
    args: object,
    t0: float,
    R0: Array,
    w0: Array,
    ts: ArrayLike,
    *,
    rtol: float = 1e-11,
    atol: float = 1e-13,
    max_steps: int = 10_000_000,
):
    """Integrate from ``t0`` and return ``(R, w)`` at the times ``ts`` (monotone, s)."""
    ts = jnp.asarray(ts)

    def vf(t, y, a):
        R = y[:9].reshape(3, 3)
        w = y[9:]
        wdot, _ = field(a, t, R, w)
        return jnp.concatenate([so3.matmul(R, so3.hat(w)).reshape(9), wdot])

    y0 = jnp.concatenate([jnp.asarray(R0).reshape(9), jnp.asarray(w0)])
    t1 = ts[-1]
    direction_dt = jnp.where(t1 >= t0, 1e-6, -1e-6)

    @jit
    def run(y0, args, ts):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vf),
            diffrax.Dopri8(),
            t0=t0,
            t1=ts[-1],
            dt0=direction_dt,
            y0=y0,
            args=args,
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            max_steps=max_steps,
        )
        return sol.ys, sol.stats["num_steps"]

    ys, nsteps = run(y0, args, ts)
    return ys[:, :9].reshape(-1, 3, 3), ys[:, 9:], int(nsteps)
