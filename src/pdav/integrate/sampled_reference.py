"""An adaptive reference for the sampled loop: the same sample loop, another integrator.

:func:`simulate_sampled_adaptive` runs the text of :mod:`pdav.integrate.sampled_source`
(measurement, eq:u at the sample, commands in flight, actuator) over the NumPy backend of
the one model source, with its ``hold`` (the plant under a held command) replaced by
``scipy.integrate.solve_ivp`` (DOP853, tight tolerances) on the vector-space chart ``(R,
omega)`` of eq:eom. Nothing of pdav's RKMK4 is used, so comparing it with the compiled
fast path checks the integration of the held intervals (the steps landing on the sample
and delay instants, saturation inside a step) independently; the actuator's closed form,
which both share, is checked against its differential equation by a test of its own. Slow (pure
Python, ~ms per sample): for tests and spot checks.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from pdav._rebind import build_backend, numpy_primitives
from pdav.errors import ParameterError
from pdav.integrate import sampled_source
from pdav.model import equations
from pdav.model.backends import numpy_backend
from pdav.model.params import Scenario

__all__ = ["simulate_sampled_adaptive"]


def _adaptive_hold(rtol: float, atol: float):
    nb = numpy_backend()

    def hold(R, w, z, c, duration, steps, plant, act, lag, slew):  # noqa: N803 - sampled_source.hold
        def rhs(s: float, y: np.ndarray) -> np.ndarray:
            Ry = tuple(float(x) for x in y[:9])
            wy = (float(y[9]), float(y[10]), float(y[11]))
            wdot = nb.held_omega_dot(plant, Ry, wy, z, c, s, act, lag, slew)  # eq:eom_1
            r = np.asarray(y[:9]).reshape(3, 3)
            s_w = np.array([[0.0, -wy[2], wy[1]], [wy[2], 0.0, -wy[0]], [-wy[1], wy[0], 0.0]])
            return np.concatenate([(r @ s_w).reshape(9), np.asarray(wdot, dtype=float)])  # eq:eom_2

        y0 = np.array([*R, *w], dtype=float)
        sol = solve_ivp(rhs, (0.0, float(duration)), y0, method="DOP853", rtol=rtol, atol=atol)
        y = sol.y[:, -1] if sol.success else np.full(12, np.nan)
        return tuple(float(x) for x in y[:9]), tuple(float(x) for x in y[9:])

    return hold


def simulate_sampled_adaptive(sc: Scenario, *, duration: float, rtol: float = 1e-12, atol: float = 1e-12):
    """The sampled loop of ``sc`` over ``duration`` s with adaptive holds (DOP853, ``rtol``,
    ``atol`` on ``R`` and ``omega`` in rad/s). Returns a
    :class:`~pdav.integrate.sampled_loop.SampledResult` like
    :func:`~pdav.integrate.sampled_loop.simulate_sampled` (``steps_per_sample`` is 0: the
    steps are the integrator's own)."""
    from pdav.integrate.sampled_kernels import pack_run
    from pdav.integrate.sampled_loop import SampledResult

    if sc.implementation is None:
        raise ParameterError(
            "[implementation]", None, "the sampled loop needs a sample_rate (add the section)"
        )
    if not (math.isfinite(duration) and duration > 0.0):
        raise ParameterError("duration", duration, "must be positive and finite (s)")
    n = int(math.ceil(duration * sc.implementation.sample_rate - 1e-9))
    row = pack_run(sc, n, 1)
    prims = {k: getattr(numpy_backend(), k) for k in equations.__all__ if k in vars(sampled_source)}
    prims.update(numpy_primitives(), hold=_adaptive_hold(rtol, atol))
    loop = build_backend(sampled_source, prims).sampled_run
    o_R, o_w, o_psi, o_ew = np.empty((n + 1, 9)), np.empty((n + 1, 3)), np.empty(n + 1), np.empty((n + 1, 3))
    o_u, o_tau, o_tpk, o_wm = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    tic = time.perf_counter()
    loop(row.R0, row.w0, row.plant, row.model, row.gains, row.ref, row.r_start, row.act, row.sens, row.lay,
         row.timing, row.noise, o_R, o_w, o_psi, o_ew, o_u, o_tau, o_tpk, o_wm)  # fmt: skip
    wall = time.perf_counter() - tic
    t = np.arange(n + 1) * sc.implementation.period
    return SampledResult(sc, t, o_R.reshape(n + 1, 3, 3), o_w, o_psi, o_ew, o_u, o_tau, o_tpk, o_wm, 0, wall)
