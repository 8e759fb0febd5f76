"""Between JAX arrays and the model source's tuples (vectors 3-tuples, matrices row-major
9-tuples), and the pytrees of parameters as the flat arrays of :mod:`pdav.model.layout`.

Every conversion indexes trailing axes, so leading batch axes broadcast; under ``jit`` the
conversions fuse away.
"""

from __future__ import annotations

import pdav._jax  # noqa: F401

import jax.numpy as jnp
from jax import Array

__all__ = ["vec", "mat", "from_vec", "from_mat", "flat_plant", "flat_gains", "flat_reference"]


def vec(v: Array) -> tuple:
    v = jnp.asarray(v)
    return (v[..., 0], v[..., 1], v[..., 2])


def mat(m: Array) -> tuple:
    m = jnp.asarray(m)
    return tuple(m[..., i, j] for i in range(3) for j in range(3))


def from_vec(t: tuple) -> Array:
    return jnp.stack(jnp.broadcast_arrays(*t), axis=-1)


def from_mat(t: tuple) -> Array:
    a = jnp.stack(jnp.broadcast_arrays(*t), axis=-1)
    return a.reshape(a.shape[:-1] + (3, 3))


def flat_plant(p) -> Array:
    """A :class:`~pdav.model.arrays.PlantArrays` as the layout's flat array (traceable)."""
    return jnp.asarray(p.flat)


def flat_gains(g) -> Array:
    parts = jnp.broadcast_arrays(jnp.asarray(g.Lambda), jnp.asarray(g.eta), jnp.asarray(g.gamma))
    return jnp.stack(parts, -1)


def flat_reference(ra) -> tuple[Array, Array]:
    """``(table, r_start)`` of a :class:`~pdav.model.reference.ReferenceArrays` (traceable)."""
    k = ra.t0.shape[0]
    rows = jnp.concatenate(
        [
            ra.axes,
            ra.t0[:, None],
            ra.durations[:, None],
            ra.angles[:, None],
            ra.c[:, None],
            ra.psi_before[:, None],
            jnp.zeros((k, 1), dtype=ra.t0.dtype),
        ],
        axis=1,
    )
    # the table keeps the reference's dtype (float64 in pdav; float32 only in benchmarks)
    head = jnp.stack([jnp.asarray(ra.spin, dtype=ra.t0.dtype), jnp.asarray(ra.consistent, dtype=ra.t0.dtype)])
    return jnp.concatenate([head, rows.reshape(-1)]), ra.r_start.reshape(k, 9)
