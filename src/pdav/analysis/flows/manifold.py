"""Flow close to the PDAV equilibria: the saddle's stable manifold and the focus' basin.

The paper's Sec. "Flow close to the PDAV equilibria" with ``R_d = I``, ``omega_d = spin e3``
constant (:func:`manifold_scenario`):

- :func:`saddle_points` samples the local stable eigenspace of the antipodal saddle per
  eq:elocs. ``method="paper"`` uses the frozen eigenvectors of eq:mat
  (:func:`pdav.analysis.linear.linearize.frozen_eigen`): ``v1``, ``v5`` and either ``v4`` (the stable real
  spin mode, ``lambda_4 = -gamma``, the default) or the printed ``v3`` (``lambda_3 = 0``,
  ``v3 = e3``; docs/design.md item 4). ``method="true"`` is pdav's own: the same point with its
  component in the unstable subspace of the *true* time-invariant linearization
  (:func:`pdav.analysis.linear.floquet.true_linearization`) removed, i.e. the spectral projection onto
  ``E^s + E^c`` along ``E^u``, so both methods share ``epsilon``, ``sigma`` and the theta
  grid. (``E^c`` is the neutral turn about the pointing axis: moving along it goes to
  another member of the family of relative equilibria, which has the same stable set.)
- :func:`focus_points` samples points near the desired focus per eq:deslocs.
- :func:`flow` integrates many points together, forward or backward (``h < 0``), with the
  LGVI (:mod:`pdav.integrate.lgvi_source`, the Numba form of :mod:`pdav.integrate.lgvi`)
  or RKMK4, on pdav's one batched loop (:mod:`pdav.integrate.batch_source`, the engine of
  basin maps and sweeps too) built with the saddle reduction: eq:dmet to the saddle and
  to the desired equilibrium reduced on the fly at every step (closest approach, when,
  when the flow enters and leaves the ball ``d < 1e-3``, final distances, max ``|omega|``,
  max Newton residual) and every ``save_every``-th state stored.
- :func:`study` runs the paper's three flows: backward ``phi^{-t}`` from the points, the
  forward check ``phi^t`` from the backward-computed points, and the forward flow from
  the points themselves; :func:`observations` puts numbers on the paper's remarks.

Perturbation convention. eq:elocs writes ``q = exp(S(Delta_q x)) (-q_d)`` and ``omega =
-omega_d + Delta_omega x``, ``x = (xi, dw)``; ``q`` alone does not fix ``R``. pdav uses
``R = exp(S(xi)) R_e`` (eq:delR at ``t = 0``), whose third column is exactly that ``q``, with
``R_e = exp(pi S(e1))`` (:func:`pdav.model.equilibria.equilibrium`). Read literally, eq:elocs puts
the ``varsigma`` term only into ``omega`` and ``v3 = e3`` has no ``omega`` part: with ``v3``
the ``varsigma sin(theta)`` term vanishes, so the points are ``theta``-symmetric
(``theta_j`` and ``theta_{n-j}`` coincide). With ``v4 = e6`` it perturbs the spin.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax.numpy as jnp
import numpy as np
import scipy.linalg

from pdav import so3
from pdav.analysis.linear.floquet import true_linearization
from pdav.analysis.linear.linearize import frozen_eigen
from pdav.errors import IntegrationError, ParameterError
from pdav.integrate.batch import dmet
from pdav.model.closed_loop import LoopArrays, loop_arrays
from pdav.model.equilibria import Equilibrium, equilibrium
from pdav.model.params import Reference, Scenario, integrator_name
from pdav.so3_array import orthogonality_error

__all__ = [
    "PAPER_EPSILON",
    "PAPER_VARSIGMA_SADDLE",
    "PAPER_VARSIGMA_FOCUS",
    "PAPER_SIGMA",
    "PAPER_POINTS",
    "FIG3_TIMES",
    "FIG5_TIMES",
    "LEAVE_DISTANCE",
    "METHODS",
    "SPIN_VECTORS",
    "INTEGRATORS",
    "LGVI_STEP_DIVISOR",
    "MAX_ANGLE_PER_STEP",
    "Points",
    "Approach",
    "Flow",
    "Study",
    "manifold_scenario",
    "theta_grid",
    "state_from_x",
    "unstable_split",
    "saddle_points",
    "focus_points",
    "dmet",
    "flow",
    "study",
    "observations",
    "spiral_pitch",
    "precision_limit",
    "summarize",
    "ManifoldSummary",
    "TrajectorySummary",
    "ApproachStats",
    "Comparison",
    "ManifoldAnalysis",
    "analyse",
    "flows_dataset",
    "Shooting",
    "refine_points",
]

PAPER_EPSILON = 1e-6  # eq:elocs and eq:deslocs
PAPER_VARSIGMA_SADDLE = 1e-6  # "epsilon = varsigma = 1e-6"
PAPER_VARSIGMA_FOCUS = 1e-7  # eq:deslocs
PAPER_SIGMA = 1.0 + 1.0j
PAPER_POINTS = 10
FIG3_TIMES = (0.0366, 0.0409, 0.0420, 0.0433, 0.0450)  # s, backward (Fig. saddle)
FIG5_TIMES = (0.0058, 0.0068, 0.0083, 0.0250)  # s, backward (Fig. focus)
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


class Approach(NamedTuple):
    """Per-trajectory reductions of eq:dmet, taken at every integration step.

    Times (s) are along the flow (negative for a backward flow); NaN means "did not
    happen within the horizon". ``time_entering_saddle``: the first step of the stay in
    ``d <= LEAVE_DISTANCE`` that contains the closest approach (0 if inside from the
    start); ``time_leaving_saddle``: the first step after the closest approach with ``d``
    above it again (NaN if the flow never came that close, or never left again).
    """

    min_distance_to_saddle: np.ndarray
    time_of_min_distance: np.ndarray
    time_entering_saddle: np.ndarray
    time_leaving_saddle: np.ndarray
    final_distance_to_saddle: np.ndarray
    final_distance_to_desired: np.ndarray

    @property
    def stay(self) -> np.ndarray:
        """Time (s) spent inside ``d < LEAVE_DISTANCE`` around the closest approach."""
        return np.abs(self.time_leaving_saddle - self.time_entering_saddle)


class Flow(NamedTuple):
    """Sampled flow of N points: ``t`` (n,), ``R`` (N, n, 3, 3), ``w`` (N, n, 3),
    ``d_saddle``/``d_desired`` (N, n) eq:dmet at the samples (the first sample is the
    initial state), ``approach`` reductions over every step, the step ``h`` (s), the
    integrator, the largest Newton residual (LGVI, else 0), ``R``'s orthogonality drift
    ``max |R^T R - I|_F`` at the end and the largest rotation per step ``|omega| |h|``."""

    t: np.ndarray
    R: np.ndarray
    w: np.ndarray
    d_saddle: np.ndarray
    d_desired: np.ndarray
    approach: Approach
    h: float
    integrator: str
    newton_residual: float
    orthogonality: float
    max_angle_per_step: float  # max |omega| |h| (rad): the resolution of the flow

    @property
    def q(self) -> np.ndarray:
        """Pointing axes ``q = R e3`` (N, n, 3)."""
        return self.R[..., :, 2]

    @property
    def spin(self) -> np.ndarray:
        """``omega . e3`` (N, n), rad/s: the colour of the paper's figures."""
        return self.w[..., 2]


#: Above this rotation per step ``|omega| |h|`` (rad) a flow is refused as unresolved.
#: Measured on the backward saddle flows to 0.045 s: RKMK4 at 0.16 rad/step is converged
#: to 4 digits in q, the LGVI at 0.16 is off by 8e-2 and at 0.04 by 5e-3 (docs/manifold.md).
MAX_ANGLE_PER_STEP = 0.2


def flow(
    model: Scenario | LoopArrays,
    R0: np.ndarray,
    w0: np.ndarray,
    duration: float,
    *,
    h: float | None = None,
    integrator: str = "lgvi",
    max_samples: int = 2000,
    threshold: float = LEAVE_DISTANCE,
    check_residual: float = 1e-10,
    threads: int | None = None,
) -> Flow:
    """Flow of the closed loop (constant reference) from ``R0`` (N,3,3), ``w0`` (N,3).

    ``duration`` (s) negative integrates backward (``phi^{-t}``). The step is ``|h|``
    (default: the scenario's integrator step), shortened so that a whole number of steps
    ends exactly at ``duration`` with at most ``max_samples`` stored samples after the
    initial one. Raises :class:`pdav.IntegrationError` if a state stops being finite or an
    LGVI Newton residual exceeds ``check_residual``. The points are integrated on
    ``threads`` threads (default one per core); the numbers do not depend on it.
    """
    integrator = integrator_name(integrator, INTEGRATORS)
    if isinstance(model, Scenario):
        h = model.integrator.step if h is None else h
        la = loop_arrays(manifold_scenario(model))
    else:
        la = model
        if h is None:
            raise ParameterError("h", h, "give the step when passing LoopArrays")
    if not (math.isfinite(duration) and duration != 0.0):
        raise ParameterError("duration", duration, "must be a finite nonzero time in s")
    h = abs(float(h))
    if not (math.isfinite(h) and h > 0.0):
        raise ParameterError("h", h, "must be a positive step in s")
    R0 = np.asarray(R0, dtype=float).reshape(-1, 3, 3)
    w0 = np.asarray(w0, dtype=float).reshape(-1, 3)
    n_min = max(1, math.ceil(abs(duration) / h - 1e-9))
    n_out = min(int(max_samples), n_min)
    save_every = math.ceil(n_min / n_out)
    n_steps = n_out * save_every
    h_eff = math.copysign(abs(duration) / n_steps, duration)
    from pdav.integrate.compiled import pack, threaded_flow_run

    Rf, _, ired, fred, S, aux_end = threaded_flow_run(
        R0, w0, 0.0, h_eff, threshold, n_steps, pack(la),
        integrator=integrator, reduction="saddle", save_every=save_every, threads=threads,
    )  # fmt: skip
    n_pts = R0.shape[0]
    Rs, ws = S[:, :, :9].reshape(n_pts, n_out + 1, 3, 3), S[:, :, 9:12]
    dss, dds = S[:, :, 13], S[:, :, 12]  # aux = (d_desired, d_saddle, Psi) at the samples
    wmax, rmax = fred[:, 1].max(), fred[:, 2].max()
    orth = orthogonality_error(Rf).max()
    if not np.all(np.isfinite(ws)):
        raise IntegrationError(
            f"the {integrator} flow stopped being finite; try a smaller step than {abs(h_eff):g} s"
        )
    rmax = float(rmax)
    angle = float(wmax) * abs(h_eff)
    if not angle <= MAX_ANGLE_PER_STEP:
        # backward flows of this high-gain loop escape: |omega| grows without bound
        raise IntegrationError(
            f"the {integrator} flow is not resolved: |omega| reached {float(wmax):.3g} rad/s, "
            f"{angle:.2g} rad per step of {abs(h_eff):g} s; shorten the horizon or the step"
        )
    if integrator == "lgvi" and not rmax <= check_residual:
        raise IntegrationError(
            f"LGVI Newton iteration did not converge (relative residual {rmax:.3g}); "
            f"use a smaller step than {abs(h_eff):g} s"
        )
    dmin = fred[:, 0]
    imin, ienter, ileave = ired[:, 0], ired[:, 1], ired[:, 2]
    times = lambda i: np.where(i >= 0, i * h_eff, np.nan) + 0.0  # noqa: E731  (no -0.0)
    inside = dmin <= threshold
    approach = Approach(
        min_distance_to_saddle=dmin,
        time_of_min_distance=times(imin),
        time_entering_saddle=np.where(inside, times(ienter), np.nan),
        time_leaving_saddle=np.where(inside, times(ileave), np.nan),
        final_distance_to_saddle=aux_end[:, 1],
        final_distance_to_desired=aux_end[:, 0],
    )
    t = np.arange(n_out + 1) * save_every * h_eff
    return Flow(
        t=t,
        R=np.ascontiguousarray(Rs),
        w=np.ascontiguousarray(ws),
        d_saddle=np.ascontiguousarray(dss),
        d_desired=np.ascontiguousarray(dds),
        approach=approach,
        h=h_eff,
        integrator=integrator,
        newton_residual=rmax,
        orthogonality=float(orth),
        max_angle_per_step=angle,
    )


class Study(NamedTuple):
    """The three flows of the section for one set of points (see :func:`study`)."""

    scenario: Scenario  # the section's scenario (constant reference)
    points: Points
    t_max: float
    t_forward: float
    backward: Flow
    forward_from_backward: Flow
    forward_from_sample: Flow


def study(
    sc: Scenario,
    which: str = "antipodal",
    method: str = "paper",
    n_points: int = PAPER_POINTS,
    t_max: float | None = None,
    t_forward: float | None = None,
    *,
    integrator: str = "lgvi",
    h: float | None = None,
    spin_vector: str = "v4",
    epsilon: float = PAPER_EPSILON,
    varsigma: float | None = None,
    sigma: complex = PAPER_SIGMA,
    max_samples: int = 2000,
) -> Study:
    """Backward flow ``phi^{-t_max}`` of the sampled points, the forward check from its
    end points and the forward flow from the points themselves (both over ``t_forward``).

    ``which``: ``"antipodal"`` (eq:elocs) or ``"desired"`` (eq:deslocs). Defaults: ``t_max``
    the last snapshot of Fig. 3 (0.045 s) or Fig. 5 (0.025 s); ``t_forward = t_max +
    0.05 s`` (long enough to settle at the desired equilibrium, whose slowest true exponent
    is ``-gamma``). ``h`` defaults to the scenario step for RKMK4 and a quarter of it for
    the LGVI (:data:`LGVI_STEP_DIVISOR`); a given ``h`` must be a positive step (s): the
    direction of each flow comes from its horizon, never from the sign of the step.
    """
    if h is not None and not (math.isfinite(h) and h > 0.0):
        raise ParameterError("h", h, "must be a positive, finite step in s")
    if which == "antipodal":
        pts = saddle_points(
            sc,
            n_points,
            epsilon,
            PAPER_VARSIGMA_SADDLE if varsigma is None else varsigma,
            sigma,
            method,
            spin_vector,
        )
        t_max = FIG3_TIMES[-1] if t_max is None else t_max
    elif which == "desired":
        if method not in METHODS:
            raise ParameterError("method", method, "must be 'paper' or 'true'")
        if method == "true":
            raise ParameterError(
                "method",
                method,
                "applies to the antipodal saddle only: the true stable subspace is a saddle "
                "construction, and the desired equilibrium is stable in every direction "
                "(use --method paper, the default, near the desired equilibrium)",
            )
        pts = focus_points(sc, n_points, epsilon, PAPER_VARSIGMA_FOCUS if varsigma is None else varsigma)
        t_max = FIG5_TIMES[-1] if t_max is None else t_max
    else:
        raise ParameterError("equilibrium", which, "must be 'antipodal' or 'desired'")
    if not (math.isfinite(t_max) and t_max > 0.0):
        raise ParameterError("t_max", t_max, "must be a positive time in s")
    t_forward = t_max + 0.05 if t_forward is None else t_forward
    if not (math.isfinite(t_forward) and t_forward > 0.0):
        raise ParameterError("t_forward", t_forward, "must be a positive time in s")
    integrator = integrator_name(integrator, INTEGRATORS)
    if h is None:
        h = sc.integrator.step / (LGVI_STEP_DIVISOR if integrator == "lgvi" else 1)
    from pdav.model.params import MAX_STEPS  # refused before allocating (issue 11)

    for name, t in (("t_max", t_max), ("t_forward", t_forward)):
        if t / h > MAX_STEPS:
            raise ParameterError(name, t, f"gives {t / h:.3g} steps of {h:g} s; the limit is {MAX_STEPS:.0e}")
    kw = dict(h=h, integrator=integrator, max_samples=max_samples)
    back = flow(sc, pts.R, pts.w, -t_max, **kw)
    fwd_b = flow(sc, back.R[:, -1], back.w[:, -1], t_forward, **kw)
    fwd_s = flow(sc, pts.R, pts.w, t_forward, **kw)
    return Study(manifold_scenario(sc), pts, float(t_max), float(t_forward), back, fwd_b, fwd_s)


# --------------------------------------------------------------------------------------
# Numbers for the paper's observations
# --------------------------------------------------------------------------------------


def _polar(q: np.ndarray, pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angle from ``pole`` (rad) and unwrapped azimuth about it (rad) of unit ``q`` (..., 3)."""
    rho = np.arctan2(np.linalg.norm(np.cross(q, pole), axis=-1), q @ pole)
    a = np.array([1.0, 0.0, 0.0]) if abs(pole[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = a - (a @ pole) * pole
    u /= np.linalg.norm(u)
    v = np.cross(pole, u)
    return rho, np.unwrap(np.arctan2(q @ v, q @ u), axis=-1)


def spiral_pitch(fl: Flow, pole: np.ndarray, rho_range: tuple[float, float]) -> np.ndarray:
    """Logarithmic-spiral pitch ``|d ln(rho) / d phi|`` of each trajectory around ``pole``.

    Least-squares slope of ``ln rho`` against the unwrapped azimuth ``phi`` over the samples
    with ``rho`` (rad) in ``rho_range``. For a linear mode ``exp((a + i b) t)`` seen on the
    sphere the pitch is ``|a / b|``; NaN where fewer than 8 samples fall in the range.
    """
    rho, phi = _polar(fl.q, np.asarray(pole, dtype=float))
    out = np.full(rho.shape[0], np.nan)
    for k in range(rho.shape[0]):
        m = (rho[k] > rho_range[0]) & (rho[k] < rho_range[1])
        if np.count_nonzero(m) >= 8:
            out[k] = abs(np.polyfit(phi[k, m], np.log(rho[k, m]), 1)[0])
    return out


def _crossings(x: np.ndarray) -> np.ndarray:
    """Indices ``i`` with a sign change between samples ``i`` and ``i+1``, per row."""
    return [np.nonzero(np.signbit(r[:-1]) != np.signbit(r[1:]))[0] for r in x]


def _first_time(fl: Flow, idx: list) -> np.ndarray:
    return np.array([fl.t[i[0] + 1] if len(i) else np.nan for i in idx])


def observations(st: Study) -> dict:
    """The paper's remarks on the flows as numbers (a JSON-ready dict).

    Saddle study: backward spiral pitch near the saddle against the frozen and true
    predictions, azimuth windings and equator crossings of the backward paths, the spin
    range at ``t_max``, the spin at the forward flows' closest approach, and the stays.
    Focus study: the same for the focus, the first equator crossing of each backward path
    and the spin there, and the first change of sign of the spin and ``q . e3`` then.
    """
    back = st.backward
    which = st.points.equilibrium
    pole = -_E3 if which == "antipodal" else _E3
    rho, phi = _polar(back.q, pole)
    q3 = back.q[..., 2]
    eq_cross = _crossings(q3)
    spin_cross = _crossings(back.spin)
    out: dict = {
        "backward_azimuth_turns": (np.abs(phi[:, -1] - phi[:, 0]) / (2 * np.pi)).tolist(),
        "backward_equator_crossings": [len(c) for c in eq_cross],
        "backward_first_equator_time": _first_time(back, eq_cross).tolist(),
        "backward_spin_at_t_max": back.spin[:, -1].tolist(),
        "backward_spin_range": [float(back.spin.min()), float(back.spin.max())],
        "backward_max_angle_from_equilibrium": rho.max(axis=1).tolist(),
    }
    eq = equilibrium(st.scenario, which)
    fz = frozen_eigen(eq).eigenvalues
    tl = true_linearization(eq, "inertial").eigenvalues
    rate = abs(eq.inertial_rate)
    # the q-plane modes: frozen v1 pair (saddle) / both pairs (focus); true: real exponents
    # seen in the co-rotating chart, so on the sphere they turn at the inertial rate
    if which == "antipodal":
        frozen_pitch = [abs(fz[0].real / fz[0].imag)]
        true_pitch = sorted({round(abs(ev.real) / rate, 12) for ev in tl if ev.real < -1e-6})
        out["backward_spiral_pitch"] = spiral_pitch(back, pole, (3e-8, 1e-3)).tolist()
    else:
        frozen_pitch = [abs(ev.real / ev.imag) for ev in fz if ev.imag > 1e-6]
        true_pitch = sorted({round(abs(ev.real) / rate, 12) for ev in tl if ev.real < -1e-6})
        # the fastest backward mode (-(Lambda/eta)) dominates only beyond ~1e-2 rad; closer
        # in the -gamma modes mix in (fitted pitch 6.2 at 3e-6..1e-5 rad, 2.16 at 1e-4..1e-3)
        out["backward_spiral_pitch"] = spiral_pitch(back, pole, (1e-2, 1e-1)).tolist()
    out["predicted_pitch_frozen"] = frozen_pitch
    out["predicted_pitch_true"] = true_pitch
    fs, fb = st.forward_from_sample, st.forward_from_backward
    idx = lambda f: np.clip(np.searchsorted(f.t, f.approach.time_of_min_distance), 0, f.t.size - 1)  # noqa: E731
    out["forward_from_sample_spin_at_min"] = fs.spin[np.arange(fs.spin.shape[0]), idx(fs)].tolist()
    out["forward_from_backward_spin_at_min"] = fb.spin[np.arange(fb.spin.shape[0]), idx(fb)].tolist()
    out["forward_from_sample_stay"] = fs.approach.stay.tolist()
    out["forward_from_backward_stay"] = fb.approach.stay.tolist()
    if which == "desired":
        out["backward_first_spin_sign_change_time"] = _first_time(back, spin_cross).tolist()
        out["backward_q3_at_spin_sign_change"] = [
            float(q3[k, c[0] + 1]) if len(c) else None for k, c in enumerate(spin_cross)
        ]
        out["backward_spin_at_first_equator"] = [
            float(back.spin[k, c[0] + 1]) if len(c) else None for k, c in enumerate(eq_cross)
        ]
        out["backward_min_spin"] = back.spin.min(axis=1).tolist()
    return out


# --------------------------------------------------------------------------------------
# Summary (what `pdav manifold --json` prints)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ApproachStats:
    """eq:dmet statistics of one trajectory of one flow (distances as eq:dmet, times in s)."""

    min_distance_to_saddle: float
    time_of_min_distance: float
    time_entering_saddle: float
    time_leaving_saddle: float
    stay_near_saddle: float
    final_distance_to_saddle: float
    final_distance_to_desired: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _stats(a: Approach, k: int) -> ApproachStats:
    return ApproachStats(
        min_distance_to_saddle=float(a.min_distance_to_saddle[k]),
        time_of_min_distance=float(a.time_of_min_distance[k]),
        time_entering_saddle=float(a.time_entering_saddle[k]),
        time_leaving_saddle=float(a.time_leaving_saddle[k]),
        stay_near_saddle=float(a.stay[k]),
        final_distance_to_saddle=float(a.final_distance_to_saddle[k]),
        final_distance_to_desired=float(a.final_distance_to_desired[k]),
    )


@dataclass(frozen=True)
class TrajectorySummary:
    """One sampled point: its grid angle theta (rad), perturbation x (xi rad, dw rad/s), its
    component along the true unstable subspace (``|x_u|``), and the stats of its three flows."""

    theta: float
    x: np.ndarray
    unstable_component: float
    backward: ApproachStats
    forward_from_sample: ApproachStats
    forward_from_backward: ApproachStats

    def to_dict(self) -> dict:
        return {
            "theta": self.theta,
            "x": self.x,
            "unstable_component": self.unstable_component,
            "backward": self.backward.to_dict(),
            "forward_from_sample": self.forward_from_sample.to_dict(),
            "forward_from_backward": self.forward_from_backward.to_dict(),
        }


@dataclass(frozen=True)
class Comparison:
    """Forward flows from one set of saddle points: per point and medians (s, eq:dmet)."""

    unstable_component: np.ndarray
    min_distance_to_saddle: np.ndarray
    time_of_min_distance: np.ndarray
    time_leaving_saddle: np.ndarray
    predicted_time_leaving: np.ndarray
    final_distance_to_desired: np.ndarray
    median_time_leaving: float
    median_min_distance: float

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class ManifoldSummary:
    """What ``pdav manifold`` reports for one study (``to_dict()``: its ``--json`` object).

    ``precision_limit`` and ``comparison`` exist for the antipodal saddle only;
    ``observations`` (:func:`observations`) when computed; ``files`` once written.
    """

    equilibrium: str
    method: str
    points: int
    t_max: float
    t_forward: float
    integrator: str
    step: float
    leave_distance: float
    trajectories: tuple[TrajectorySummary, ...]
    max_newton_residual: float
    max_orthogonality_error: float
    max_angle_per_step: float
    precision_limit: Mapping[str, float] | None = None
    comparison: Mapping[str, Comparison] | None = None
    observations: Mapping[str, Any] | None = None
    files: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        out: dict[str, Any] = {
            "equilibrium": self.equilibrium,
            "method": self.method,
            "points": self.points,
            "t_max": self.t_max,
            "t_forward": self.t_forward,
            "integrator": self.integrator,
            "step": self.step,
            "leave_distance": self.leave_distance,
            "trajectories": [t.to_dict() for t in self.trajectories],
            "checks": {
                "max_newton_residual": self.max_newton_residual,
                "max_orthogonality_error": self.max_orthogonality_error,
                "max_angle_per_step": self.max_angle_per_step,
            },
        }
        if self.precision_limit is not None:
            out["precision_limit"] = dict(self.precision_limit)
        if self.comparison is not None:
            out["comparison"] = {k: v.to_dict() for k, v in self.comparison.items()}
        if self.observations is not None:
            out["observations"] = dict(self.observations)
        if self.files:
            out["files"] = list(self.files)
        return out


def precision_limit(
    sc: Scenario, leave_distance: float = LEAVE_DISTANCE, epsilon: float = PAPER_EPSILON
) -> dict:
    """How long a double-precision flow can stay within ``leave_distance`` of the saddle.

    Whatever the starting point, rounding seeds the unstable mode at every step and the
    seed grows like ``exp(Re(lambda_u) t)``, so a flow leaves after ``ln(leave_distance /
    delta) / Re(lambda_u)``. ``delta`` is set by the spinning attitude: ``R``'s entries are
    O(1) (it turns at 1000 rad/s), each step rounds them at ``eps``, which tilts ``q`` by
    ~``eps`` rad; in the unstable mode such a tilt comes with a body-rate amplitude of
    order ``eps |omega_d|`` rad/s (2.2e-13; measured 1.1e-13, from the exit at 11.0 ms of
    points whose unstable component is exactly zero). Shooting (:func:`refine_points`)
    cancels that deterministic rounding up to its horizon; then what is left is the
    resolution of the initial state itself, ``eps * epsilon`` (the transverse components
    of points ``epsilon`` from the saddle are resolved to their own ulp), which bounds the
    stay by ``ln(leave_distance / (eps epsilon)) / Re(lambda_u)``. Both are returned with
    the true and the frozen unstable exponents (1/s).
    """
    eq = equilibrium(manifold_scenario(sc), "antipodal")
    _, _, lam_u = unstable_split(eq)
    frozen = frozen_eigen(eq).eigenvalues
    lu = float(np.max(lam_u.real))
    eps = float(np.finfo(float).eps)
    floor = eps * abs(eq.spin)
    return {
        "eps_machine": eps,
        "rate_floor": floor,
        "unstable_exponent_true": lu,
        "unstable_exponent_frozen": float(np.max(frozen.real)),
        "max_time_near_saddle": math.log(leave_distance / floor) / lu,
        "max_time_with_shooting": math.log(leave_distance / (eps * epsilon)) / lu,
    }


def _comparison(pts: Points, a: Approach, lim: dict) -> Comparison:
    un = np.maximum(np.nan_to_num(pts.unstable_norm), lim["rate_floor"])
    return Comparison(
        unstable_component=pts.unstable_norm,
        min_distance_to_saddle=a.min_distance_to_saddle,
        time_of_min_distance=a.time_of_min_distance,
        time_leaving_saddle=a.time_leaving_saddle,
        predicted_time_leaving=np.log(LEAVE_DISTANCE / un) / lim["unstable_exponent_true"],
        final_distance_to_desired=a.final_distance_to_desired,
        median_time_leaving=float(np.nanmedian(a.time_leaving_saddle)),
        median_min_distance=float(np.nanmedian(a.min_distance_to_saddle)),
    )


def summarize(
    st: Study,
    other: Study | None = None,
    obs: dict | None = None,
    extra: dict[str, tuple[Points, Flow]] | None = None,
) -> ManifoldSummary:
    """The summary of a study (``to_dict()``: the keys of ``pdav manifold --json``).

    ``other``: the same points sampled with the other method (antipodal only), whose
    forward flows from the samples are reported beside this study's under ``comparison``;
    ``extra``: more ``name -> (points, forward flow)`` entries for it (e.g. shooting).
    """
    pts = st.points
    flows = (st.backward, st.forward_from_backward, st.forward_from_sample)
    trajectories = tuple(
        TrajectorySummary(
            theta=float(pts.theta[k]),
            x=pts.x[k],
            unstable_component=float(pts.unstable_norm[k]),
            backward=_stats(st.backward.approach, k),
            forward_from_sample=_stats(st.forward_from_sample.approach, k),
            forward_from_backward=_stats(st.forward_from_backward.approach, k),
        )
        for k in range(pts.theta.size)
    )
    lim = comp = None
    if pts.equilibrium == "antipodal":
        lim = precision_limit(st.scenario)
        studies = {pts.method: st}
        if other is not None:
            studies[other.points.method] = other
        comp = {n: _comparison(x.points, x.forward_from_sample.approach, lim) for n, x in studies.items()}
        for name, (p, f) in (extra or {}).items():
            comp[name] = _comparison(p, f.approach, lim)
    return ManifoldSummary(
        equilibrium=pts.equilibrium,
        method=pts.method,
        points=int(pts.theta.size),
        t_max=st.t_max,
        t_forward=st.t_forward,
        integrator=st.backward.integrator,
        step=abs(st.backward.h),
        leave_distance=LEAVE_DISTANCE,
        trajectories=trajectories,
        max_newton_residual=max(f.newton_residual for f in flows),
        max_orthogonality_error=max(f.orthogonality for f in flows),
        max_angle_per_step=max(f.max_angle_per_step for f in flows),
        precision_limit=lim,
        comparison=comp,
        observations=obs,
    )


def flows_dataset(st: Study):
    """The three flows of a study as an xarray Dataset (dims ``point``, ``sample_*``)."""
    import xarray as xr

    data = {}
    coords = {"point": np.arange(st.points.theta.size), "xyz": ["x", "y", "z"]}
    for name in ("backward", "forward_from_backward", "forward_from_sample"):
        f = getattr(st, name)
        dim = f"sample_{name}"
        coords[f"t_{name}"] = ((dim,), f.t, {"units": "s"})
        data[f"q_{name}"] = (("point", dim, "xyz"), f.q, {"long_name": "pointing axis R e3"})
        data[f"omega_{name}"] = (("point", dim, "xyz"), f.w, {"units": "rad/s", "long_name": "body rate"})
        data[f"d_saddle_{name}"] = (("point", dim), f.d_saddle, {"long_name": "eq:dmet to (-q_d, -omega_d)"})
        data[f"d_desired_{name}"] = (("point", dim), f.d_desired, {"long_name": "eq:dmet to (q_d, omega_d)"})
    data["theta"] = (("point",), st.points.theta, {"units": "rad"})
    data["x"] = (("point", "coord"), st.points.x, {"long_name": "perturbation (xi [rad], dw [rad/s])"})
    return xr.Dataset(
        data,
        coords=coords,
        attrs={
            "equilibrium": st.points.equilibrium,
            "method": st.points.method,
            "integrator": st.backward.integrator,
            "t_max": st.t_max,
            "t_forward": st.t_forward,
        },
    )


@dataclass(frozen=True)
class ManifoldAnalysis:
    """One ``pdav manifold`` run: the study (its flows) and its summary."""

    study: Study
    summary: ManifoldSummary

    def to_dict(self) -> dict:
        return self.summary.to_dict()

    def to_xarray(self):
        return flows_dataset(self.study)


def analyse(
    sc: Scenario,
    which: str = "antipodal",
    method: str = "paper",
    n_points: int = PAPER_POINTS,
    *,
    t_max: float | None = None,
    t_forward: float | None = None,
    integrator: str = "lgvi",
    h: float | None = None,
    spin_vector: str = "v4",
    shoot: float = 0.0,
) -> ManifoldAnalysis:
    """The study of ``which``/``method`` with its observations; at the saddle also the other
    method's forward flows and, for ``shoot > 0`` (s), the shooting-refined true points."""
    if not (math.isfinite(shoot) and shoot >= 0.0):
        raise ParameterError("shoot", shoot, "must be a finite shooting horizon >= 0 s (0 = off)")
    kw = dict(t_max=t_max, t_forward=t_forward, integrator=integrator, h=h, spin_vector=spin_vector)
    st = study(sc, which, method, n_points, **kw)
    other = None
    extra = {}
    if which == "antipodal":
        other = study(sc, which, "true" if method == "paper" else "paper", n_points, **kw)
        if shoot > 0.0:
            true = st if method == "true" else other
            hh = abs(true.backward.h)
            sh = refine_points(sc, true.points, shoot, integrator=integrator, h=hh)
            fwd = flow(sc, sh.points.R, sh.points.w, true.t_forward, h=hh, integrator=integrator)
            extra["true+shooting"] = (sh.points, fwd)
    return ManifoldAnalysis(st, summarize(st, other, observations(st), extra))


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
