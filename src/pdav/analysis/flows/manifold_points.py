"""Starting points on the local manifolds of the PDAV equilibria: the paper's eq:elocs and
eq:deslocs, in its reading and in the true exponents' (semantics:
:mod:`pdav.analysis.flows.manifold`)."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax.numpy as jnp
import numpy as np
import scipy.linalg

from pdav import so3
from pdav.analysis.linear.floquet import true_linearization
from pdav.analysis.linear.linearize import frozen_eigen
from pdav.errors import ParameterError
from pdav.model.equilibria import Equilibrium, equilibrium
from pdav.model.params import Reference, Scenario
from pdav.model.time_scales import Rate, time_scale

__all__ = [
    "PAPER_EPSILON",
    "PAPER_VARSIGMA_SADDLE",
    "PAPER_VARSIGMA_FOCUS",
    "PAPER_SIGMA",
    "PAPER_POINTS",
    "FIG3_TIMES",
    "FIG5_TIMES",
    "FORWARD_EXTRA",
    "WINDOW_RATES",
    "snapshot_times",
    "LEAVE_DISTANCE",
    "LGVI_STEP_DIVISOR",
    "METHODS",
    "SPIN_VECTORS",
    "INTEGRATORS",
    "manifold_scenario",
    "theta_grid",
    "Points",
    "state_from_x",
    "unstable_split",
    "saddle_points",
    "focus_points",
]

PAPER_EPSILON = 1e-6  # eq:elocs and eq:deslocs
PAPER_VARSIGMA_SADDLE = 1e-6  # "epsilon = varsigma = 1e-6"
PAPER_VARSIGMA_FOCUS = 1e-7  # eq:deslocs
PAPER_SIGMA = 1.0 + 1.0j
PAPER_POINTS = 10
FIG3_TIMES = (0.0366, 0.0409, 0.0420, 0.0433, 0.0450)  # s, backward (Fig. saddle)
FIG5_TIMES = (0.0058, 0.0068, 0.0083, 0.0250)  # s, backward (Fig. focus)
#: s: the forward flows run this much longer than the backward one (the paper's gains: 25
#: time constants 1/gamma, enough to settle at the desired equilibrium)
FORWARD_EXTRA = 0.05
#: the rate (pdav.model.time_scales) each window is about: backward from the saddle its
#: stable modes (-gamma) grow; backward from the focus both modes grow (the sliding one
#: first: the equator crossing at 0.0068 s is ln(1/epsilon) / (Lambda/eta)), and neither may
#: grow through more time constants than the paper's (a sensor head with Lambda/eta close
#: to gamma overflows in a window scaled by Lambda/eta alone); forward, the flows settle at
#: the slowest one
WINDOW_RATES: dict[str, Rate] = {"antipodal": "gamma", "desired": "every", "forward": "slowest"}
#: A flow "leaves" the saddle when eq:dmet to it rises above this again (the issue's choice).
LEAVE_DISTANCE = 1e-3
#: The LGVI is 2nd order: by default :func:`study` runs it at the scenario step / 4
#: (1.25e-6 s), where its backward flows at t = 0.045 s agree with RKMK4 at 5e-6 s to
#: ~5e-3 in q (at 5e-6 s the difference is up to 8e-2; measured, docs/manifold.md).
LGVI_STEP_DIVISOR = 4
METHODS = ("paper", "true")
SPIN_VECTORS = ("v4", "v3")
#: the integrators of the flows (pdav.model.params.IntegratorName; "rk4" is accepted for rkmk4)
INTEGRATORS = ("lgvi", "rkmk4")

_E3 = np.array([0.0, 0.0, 1.0])


def snapshot_times(sc: Scenario, which: str) -> tuple[float, ...]:
    """Fig. 3's (``"antipodal"``) or Fig. 5's (``"desired"``) backward snapshot times for
    ``sc``'s gains (s): the paper's times :func:`pdav.model.time_scales.time_scale` of the
    window's rate, so the last one is :func:`pdav.analysis.flows.manifold.study`'s default
    horizon; the paper's own for its gains."""
    times = FIG3_TIMES if which == "antipodal" else FIG5_TIMES
    k = time_scale(sc.gains, WINDOW_RATES[which])
    return tuple(t * k for t in times)


def manifold_scenario(sc: Scenario) -> Scenario:
    """``sc`` with the section's constant reference: ``R_d = I``, ``omega_d = spin e3``.

    The plant, controller model, gains, spin and integrator step are kept; the pointing
    segments and hold are dropped (a reference with no segments is a pure hold at ``R_d =
    I``). Both reference kinds give the same closed loop then (see
    :func:`pdav.model.equilibria.constant_reference`).
    """
    ref = Reference(kind=sc.reference.kind, spin=sc.reference.spin, hold=0.0, segments=())
    return dataclasses.replace(sc, reference=ref)


def theta_grid(n: int) -> np.ndarray:
    """``n`` angles ``2 pi j / n``, ``j = 0..n-1``, in ``[0, 2 pi)`` (rad)."""
    if int(n) != n or n < 1:
        raise ParameterError("points", n, "must be a whole number >= 1")
    return 2.0 * np.pi * np.arange(int(n)) / int(n)


class Points(NamedTuple):
    """Sampled initial states near an equilibrium.

    ``R`` (N, 3, 3), ``w`` (N, 3) body rad/s, ``x`` (N, 6) the perturbation ``(xi [rad,
    inertial], dw [rad/s, body])`` of eq:elocs/eq:deslocs, ``theta`` (N,) rad,
    ``unstable_norm`` (N,) the 2-norm of the component of ``x`` in the true unstable
    subspace (NaN at the desired focus, which has none).
    """

    R: np.ndarray
    w: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    equilibrium: str
    method: str
    unstable_norm: np.ndarray


def state_from_x(eq: Equilibrium, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``R = exp(S(xi)) R_e`` (eq:delR), ``omega = omega_e + dw`` (eq:delo), batched."""
    x = np.asarray(x, dtype=float).reshape(-1, 6)
    R = np.asarray(so3.matmul(so3.expm_so3(jnp.asarray(x[:, :3])), eq.R))
    w = np.asarray(eq.omega)[None, :] + x[:, 3:]
    return R, w


def unstable_split(eq: Equilibrium) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal bases of the true unstable and stable+centre subspaces at ``t = 0``.

    From the time-invariant linearization in the co-rotating chart (which coincides with
    the paper's inertial ``xi`` at ``t = 0``), by ordered real Schur decompositions; robust
    also for the repeated eigenvalues it has (``+Lambda/eta`` twice, ``-gamma`` three times
    at the saddle). Returns ``(Q_u, Q_sc, lambda_u)``.
    """
    tl = true_linearization(eq, "inertial")
    A = np.asarray(tl.A)
    scale = max(1.0, float(np.max(np.abs(tl.eigenvalues))))
    tol = 1e-9 * scale
    _, zu, ku = scipy.linalg.schur(A, output="real", sort=lambda re, im: re > tol)
    _, zs, ks = scipy.linalg.schur(A, output="real", sort=lambda re, im: re <= tol)
    lam_u = tl.eigenvalues[tl.eigenvalues.real > tol]
    return zu[:, :ku], zs[:, :ks], lam_u


def _remove_unstable(eq: Equilibrium, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spectral projection of ``x`` (N, 6) onto ``E^s + E^c`` along ``E^u``, and ``|x_u|``."""
    qu, qsc, _ = unstable_split(eq)
    if qu.shape[1] == 0:
        return x, np.full(x.shape[0], np.nan)
    basis = np.hstack([qsc, qu])
    coef = np.linalg.solve(basis, x.T)
    x_sc = (qsc @ coef[: qsc.shape[1]]).T
    x_u = (qu @ coef[qsc.shape[1] :]).T
    return x_sc, np.linalg.norm(x_u, axis=1)


def saddle_points(
    sc: Scenario,
    n: int = PAPER_POINTS,
    epsilon: float = PAPER_EPSILON,
    varsigma: float = PAPER_VARSIGMA_SADDLE,
    sigma: complex = PAPER_SIGMA,
    method: str = "paper",
    spin_vector: str = "v4",
) -> Points:
    """Points of eq:elocs near the antipodal saddle (see the module docstring).

    ``epsilon``, ``varsigma`` dimensionless scales of the eigenvector combination (the
    eigenvectors are unit 2-norm in ``(xi [rad], dw [rad/s])``); ``sigma`` complex.
    """
    if method not in METHODS:
        raise ParameterError("method", method, "must be 'paper' or 'true'")
    if spin_vector not in SPIN_VECTORS:
        raise ParameterError("spin_vector", spin_vector, "must be 'v4' (default) or 'v3' (literal)")
    for name, v in (("epsilon", epsilon), ("varsigma", varsigma)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ParameterError(name, v, "must be a finite number >= 0")
    sc = manifold_scenario(sc)
    eq = equilibrium(sc, "antipodal")
    es = frozen_eigen(eq)
    lam = es.eigenvalues
    # paper order (Sec. anti): v1 stable pair, v3 lambda = 0, v4 = -gamma, v5 = conj(v1)
    if not (lam[0].real < 0.0 and lam[3].real < 0.0 and abs(lam[2]) < 1e-6 * abs(lam[3])):
        raise ParameterError(
            "equilibrium",
            "antipodal",
            f"frozen eigenvalues {lam} are not in the paper's pattern (v1, v5 stable, "
            "lambda_3 = 0, lambda_4 < 0); eq:elocs does not apply to these gains",
        )
    v1, v5 = es.eigenvectors[:, 0], es.eigenvectors[:, 4]
    vs = es.eigenvectors[:, 3 if spin_vector == "v4" else 2].real
    theta = theta_grid(n)
    pair = sigma * v1 + np.conj(sigma) * v5  # real up to rounding
    xc = epsilon * np.cos(theta)[:, None] * pair.real[None, :]
    x = np.zeros((theta.size, 6))
    x[:, :3] = xc[:, :3]  # Delta_q {eps cos(theta)(sigma v1 + conj(sigma) v5)}: eq:elocs, q
    # Delta_omega (eps cos(theta)(...) + varsigma sin(theta) v_k): eq:elocs, omega
    x[:, 3:] = xc[:, 3:] + varsigma * np.sin(theta)[:, None] * vs[None, 3:]
    if method == "true":
        x, _ = _remove_unstable(eq, x)
    _, un = _remove_unstable(eq, x)
    R, w = state_from_x(eq, x)
    return Points(R, w, x, theta, "antipodal", method, un)


def focus_points(
    sc: Scenario,
    n: int = PAPER_POINTS,
    epsilon: float = PAPER_EPSILON,
    varsigma: float = PAPER_VARSIGMA_FOCUS,
) -> Points:
    """Points of eq:deslocs near the desired focus: ``xi = dw_12 = epsilon (cos, sin, 0)``.

    ``q = exp(S(xi)) q_d``, ``omega = omega_d + epsilon (cos theta e1 + sin theta e2) +
    varsigma e3`` (rad, rad/s), ``R = exp(S(xi))`` (``R_e = I``).
    """
    for name, v in (("epsilon", epsilon), ("varsigma", varsigma)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ParameterError(name, v, "must be a finite number >= 0")
    eq = equilibrium(manifold_scenario(sc), "desired")
    theta = theta_grid(n)
    ring = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=1)
    x = np.concatenate([epsilon * ring, epsilon * ring + varsigma * _E3[None, :]], axis=1)
    R, w = state_from_x(eq, x)
    return Points(R, w, x, theta, "desired", "paper", np.full(theta.size, np.nan))
