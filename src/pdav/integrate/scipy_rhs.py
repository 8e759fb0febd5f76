"""The closed loop as a ``scipy.integrate.solve_ivp`` right-hand side, from the one model source.

State ``y = (R row-major (9), omega (3))``; ``R_dot = R S(omega)`` (eq:eom_2) and ``omega_dot``
from :func:`pdav.model.equations.closed_loop` evaluated by the NumPy backend. This is the
baseline pdav's benchmarks time against (a general-purpose adaptive integrator on a
vector-space chart of SO(3), so ``R`` drifts off the group at its tolerance), and an
independent integrator for tests: nothing of pdav's own integrators is used.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pdav.model.arrays import pack_loop
from pdav.model.backends import numpy_backend
from pdav.model.params import Scenario

__all__ = ["closed_loop_ode"]


def closed_loop_ode(sc: Scenario) -> Callable[[float, np.ndarray], np.ndarray]:
    """``f(t, y)`` for ``solve_ivp``: the true plant under eq:u with the scenario's reference."""
    from pdav.model.closed_loop import loop_arrays

    packed = pack_loop(loop_arrays(sc))
    loop = numpy_backend().closed_loop

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        R = tuple(float(x) for x in y[:9])
        w = (float(y[9]), float(y[10]), float(y[11]))
        wdot = loop(float(t), R, w, *packed)[0]
        r = np.asarray(y[:9]).reshape(3, 3)
        r_dot = r @ np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])  # R S(omega)
        return np.concatenate([r_dot.reshape(9), np.asarray(wdot, dtype=float)])

    return rhs
