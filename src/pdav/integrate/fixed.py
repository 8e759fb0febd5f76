"""Fixed-step flows with decimated output, compiled once with ``lax.scan``.

The time of step ``i`` is ``t0 + i h`` (an integer counter, so no rounding accumulates in
``t``). Between two output samples the inner scan also keeps the running maximum of
``|aux|`` (any diagnostics the vector field reports), so maxima such as the peak torque
are taken over every step, not only over the decimated samples.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax
import jax.numpy as jnp
from jax import Array

from pdav.integrate.lgvi import lgvi_step
from pdav.integrate.lie_rk import rkmk4_step

__all__ = ["sample_flow", "STEPPERS"]

STEPPERS: dict[str, Callable] = {"rkmk4": rkmk4_step, "lgvi": lgvi_step}


@partial(jax.jit, static_argnames=("field", "n_samples", "steps_per_sample", "method", "unroll"))
def sample_flow(
    field: Callable,
    args: object,
    t0: Array,
    R0: Array,
    w0: Array,
    h: Array,
    n_samples: int,
    steps_per_sample: int,
    method: str = "rkmk4",
    unroll: int = 1,
):
    """Integrate ``R_dot = R S(w)``, ``w_dot = field(args, t, R, w)[0]`` with a fixed step.

    Returns ``(t, R, w, aux_max)`` at the ``n_samples`` sample times ``t0 + k m h``,
    ``k = 1..n_samples``, ``m = steps_per_sample`` (the initial state is not included),
    and ``aux_max`` of shape ``(n_samples, ...)``: the max of ``|aux|`` over the steps
    that end at each sample. ``h < 0`` integrates backward.
    """
    stepper = STEPPERS[method]
    f = partial(field, args)
    _, aux0 = f(t0, R0, w0)

    def inner(carry, _):
        i, R, w, amax = carry
        t = t0 + i * h
        R1, w1, aux = stepper(f, t, R, w, h)
        return (i + 1, R1, w1, jnp.maximum(amax, jnp.abs(aux))), None

    def outer(carry, _):
        i, R, w, _ = carry
        start = (i, R, w, jnp.zeros_like(aux0))
        (i, R, w, amax), _ = jax.lax.scan(inner, start, None, length=steps_per_sample, unroll=unroll)
        return (i, R, w, amax), (t0 + i * h, R, w, amax)

    init = (jnp.asarray(0, dtype=jnp.int64), R0, w0, jnp.zeros_like(aux0))
    _, out = jax.lax.scan(outer, init, None, length=n_samples)
    return out
