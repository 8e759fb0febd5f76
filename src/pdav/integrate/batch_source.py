"""The one batched loop of pdav: many trajectories, reductions on the fly, optional samples.

:mod:`pdav.integrate.compiled` builds this text with Numba once per (stepper, vector field,
reduction, sample store); every name below that raises is a placeholder the build rebinds
(the mechanism of :mod:`pdav.model.backends`):

- ``step(t, R, w, h, args) -> (R1, w1, aux, residual)``: one step from the state at ``t``,
  ``aux`` evaluated at that (start) state, ``residual`` the integrator's own convergence
  check (0 for explicit methods): :func:`pdav.integrate.kernel_source.rkmk4_flow_step` or
  :func:`pdav.integrate.lgvi_source.lgvi_flow_step`.
- ``aux_of(t, R, w, args) -> aux`` at the final state.
- ``red_load(ired, fred, b)``, ``reduce(red, i, w, aux, residual, par)``,
  ``red_save(ired, fred, b, red)``: a reduction over the states ``i = 0 .. n`` of each
  trajectory, kept in registers as a tuple and stored in the integer and float rows
  ``ired[b]``, ``fred[b]`` between calls (their initial values are set by the caller); the
  reductions are in :mod:`pdav.integrate.kernel_source`.
- ``store(S, b, k, R, w, aux)``: sample ``k`` of row ``b``, taken at every state ``i`` with
  ``i % save_every == 0`` (``save_every = 0``: none).
- ``N_AUX``: the length of ``aux``; ``prange``: ``range`` (pdav's builds; threads run
  chunks side by side, so no nested parallelism inside Dask workers or thread pools).

Each trajectory is one loop with its state in registers and nothing stored per step;
callers slice long horizons into several calls (an interrupt is then answered between
slices), so the step index ``i`` is global: the time is ``t0 + i h`` (no rounding
accumulates in ``t``).
"""

from __future__ import annotations

__all__ = ["batch_chunk", "batch_final"]

N_AUX = 1
prange = range


def step(t, R, w, h, args):  # rebound per build
    raise NotImplementedError


def aux_of(t, R, w, args):  # rebound per build
    raise NotImplementedError


def red_load(ired, fred, b):  # rebound per build
    raise NotImplementedError


def reduce(red, i, w, aux, res, par):  # rebound per build
    raise NotImplementedError


def red_save(ired, fred, b, red):  # rebound per build
    raise NotImplementedError


def store(S, b, k, R, w, aux):  # rebound per build
    raise NotImplementedError


def batch_chunk(R, w, t0, i0, n_steps, h, args, par, ired, fred, S, save_every):
    """Advance every row of ``R`` (B, 9), ``w`` (B, 3) by ``n_steps`` steps of ``h`` from step
    index ``i0``, in place, updating the reduction rows ``ired``, ``fred`` in place and
    storing the samples that fall on states ``i0 .. i0 + n_steps - 1`` into ``S``."""
    for b in prange(R.shape[0]):
        Rb = (R[b, 0], R[b, 1], R[b, 2], R[b, 3], R[b, 4], R[b, 5], R[b, 6], R[b, 7], R[b, 8])
        wb = (w[b, 0], w[b, 1], w[b, 2])
        red = red_load(ired, fred, b)
        for i in range(i0, i0 + n_steps):
            R1, w1, aux, res = step(t0 + i * h, Rb, wb, h, args)
            red = reduce(red, i, wb, aux, res, par)
            if save_every > 0 and i % save_every == 0:
                store(S, b, i // save_every, Rb, wb, aux)
            Rb = R1
            wb = w1
        for j in range(9):
            R[b, j] = Rb[j]
        for j in range(3):
            w[b, j] = wb[j]
        red_save(ired, fred, b, red)


def batch_final(R, w, t0, i_end, h, args, par, ired, fred, S, save_every, aux_end):
    """The reductions' last term at step ``i_end`` (the horizon), its sample, and its ``aux``
    into ``aux_end`` (B, N_AUX)."""
    for b in prange(R.shape[0]):
        Rb = (R[b, 0], R[b, 1], R[b, 2], R[b, 3], R[b, 4], R[b, 5], R[b, 6], R[b, 7], R[b, 8])
        wb = (w[b, 0], w[b, 1], w[b, 2])
        aux = aux_of(t0 + i_end * h, Rb, wb, args)
        red_save(ired, fred, b, reduce(red_load(ired, fred, b), i_end, wb, aux, 0.0, par))
        if save_every > 0 and i_end % save_every == 0:
            store(S, b, i_end // save_every, Rb, wb, aux)
        for j in range(N_AUX):
            aux_end[b, j] = aux[j]
