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
from pdav._jax import jit

import jax
import jax.numpy as jnp
from jax import Array

from pdav.integrate.lgvi import lgvi_step
from pdav.integrate.lie_rk import rkmk4_step

__all__ = ["sample_flow", "STEPPERS"]

STEPPERS: dict[str, Callable] = {"rkmk4": rkmk4_step, "lgvi": lgvi_step}


@partial(jit, static_argnames=("field", "n_samples", "method"))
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
    first_steps: int | None = None,
):
    """Integrate ``R_dot = R S(w)``, ``w_dot = field(args, t, R, w)[0]`` with a fixed step.

    Returns ``(t, R, w, aux_max)`` at the ``n_samples`` sample times ``t0 + (f + (k - 1) m) h``,
    ``k = 1..n_samples``, ``m = steps_per_sample``, ``f = first_steps`` (default ``m``: the
    times ``t0 + k m h``; the initial state is not included),
    and ``aux_max`` of shape ``(n_samples, ...)``: the max of ``|aux|`` over the steps
    that end at each sample. ``h < 0`` integrates backward.

    ``steps_per_sample`` is traced (a ``fori_loop`` whose trip count is an argument), not a
    static argument: one compilation serves every step count, so the monodromy of a new
    scenario (:func:`pdav.analysis.linear.floquet.monodromy`, 3.6 s to compile) reuses the
    program of the last one from JAX's disk cache. ``n_samples`` shapes the output, so it
    stays static. ``first_steps`` (traced as well; default ``steps_per_sample``) steps
    come before the first sample, so that a flow measured over a late window returns only
    that window's samples: the program does not change with where the window starts.
    """
    stepper = STEPPERS[method]
    f = partial(field, args)
    _, aux0 = f(t0, R0, w0)

    def inner(_, carry):
        i, R, w, amax = carry
        t = t0 + i * h
        R1, w1, aux = stepper(f, t, R, w, h)
        return i + 1, R1, w1, jnp.maximum(amax, jnp.abs(aux))

    first = steps_per_sample if first_steps is None else first_steps

    def outer(carry, k):
        i, R, w, _ = carry
        start = (i, R, w, jnp.zeros_like(aux0))
        i, R, w, amax = jax.lax.fori_loop(0, jnp.where(k == 0, first, steps_per_sample), inner, start)
        return (i, R, w, amax), (t0 + i * h, R, w, amax)

    init = (jnp.asarray(0, dtype=jnp.int64), R0, w0, jnp.zeros_like(aux0))
    _, out = jax.lax.scan(outer, init, jnp.arange(n_samples))
    return out
