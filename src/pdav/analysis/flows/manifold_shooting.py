"""Optional: Newton (chord) shooting of the points onto the stable manifold, so that their
flows stay near the saddle for longer."""

from __future__ import annotations

import math
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax.numpy as jnp
import numpy as np
import scipy.linalg

from pdav.analysis.flows.manifold_flow import flow
from pdav.analysis.flows.manifold_points import (
    Points,
    _remove_unstable,
    manifold_scenario,
    state_from_x,
    unstable_split,
)
from pdav.analysis.linear.floquet import true_linearization
from pdav.errors import ParameterError
from pdav.model.equilibria import equilibrium
from pdav.model.params import Scenario

__all__ = ["Shooting", "refine_points"]

# --------------------------------------------------------------------------------------
# Optional: Newton (chord) shooting onto the stable manifold
# --------------------------------------------------------------------------------------


class Shooting(NamedTuple):
    """Result of :func:`refine_points`: the refined points and the unstable coordinates
    (rad/s-scale, 2 per point) of the state at ``T`` after each iteration (N, iters+1, 2)."""

    points: Points
    horizon: float
    residuals: np.ndarray


def refine_points(
    sc: Scenario,
    pts: Points,
    horizon: float = 0.005,
    iterations: int = 3,
    *,
    integrator: str = "lgvi",
    h: float | None = None,
    max_samples: int = 2000,
) -> Shooting:
    """Move saddle points onto ``W^s`` of the *discrete* flow by shooting on ``E^u``.

    Unknowns: the two coordinates ``a`` of the correction ``x0 + Q_u a`` in the true
    unstable subspace; equations: the unstable coordinates of the state at ``horizon``
    (s) in the co-rotating chart (:func:`pdav.analysis.linear.floquet.coordinates`) vanish. The Jacobian is
    the linear one, ``C_u expm(A T) Q_u`` (a chord iteration; the flow within 1e-6 of the
    saddle is linear to ~1e-6 and the integrator's to ``(h lambda)^2``). What it can reach
    is bounded by how finely ``omega`` near 1000 rad/s can be represented (see
    :func:`precision_limit`).
    """
    from pdav.analysis.linear.floquet import coordinates

    if pts.equilibrium != "antipodal":
        raise ParameterError("points", pts.equilibrium, "shooting applies to the antipodal saddle only")
    if not (math.isfinite(horizon) and horizon > 0.0):
        raise ParameterError("horizon", horizon, "must be a positive, finite shooting horizon in s")
    if not (isinstance(iterations, int) and not isinstance(iterations, bool) and iterations >= 0):
        raise ParameterError("iterations", iterations, "must be an integer >= 0")
    if h is not None and not (math.isfinite(h) and h > 0.0):
        raise ParameterError("h", h, "must be a positive, finite step in s")
    sc = manifold_scenario(sc)
    eq = equilibrium(sc, "antipodal")
    qu, qsc, _ = unstable_split(eq)
    basis = np.hstack([qsc, qu])
    cu = np.linalg.inv(basis)[qsc.shape[1] :]  # unstable coordinates of a chart vector
    A = np.asarray(true_linearization(eq, "inertial").A)
    jac = cu @ scipy.linalg.expm(A * horizon) @ qu

    def coords(R, w):  # eager: Equilibrium's properties need concrete values
        return np.array([np.asarray(coordinates(eq, R[k], w[k], "inertial", horizon)) for k in range(len(R))])

    x = np.array(pts.x, dtype=float)
    hist = []
    for it in range(iterations + 1):
        R, w = state_from_x(eq, x)
        f = flow(sc, R, w, horizon, h=h, integrator=integrator, max_samples=max_samples)
        r = coords(jnp.asarray(f.R[:, -1]), jnp.asarray(f.w[:, -1])) @ cu.T
        hist.append(r)
        if it < iterations:
            x = x - (qu @ np.linalg.solve(jac, r.T)).T
    _, un = _remove_unstable(eq, x)
    R, w = state_from_x(eq, x)
    refined = Points(R, w, x, pts.theta, "antipodal", pts.method + "+shooting", un)
    return Shooting(refined, float(horizon), np.stack(hist, axis=1))
