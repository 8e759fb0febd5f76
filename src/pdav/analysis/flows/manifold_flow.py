"""Flows of the closed loop from the manifold points, forward and backward, with their
approach to the saddle (semantics: :mod:`pdav.analysis.flows.manifold`)."""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np

from pdav.analysis.flows.manifold_points import (
    FORWARD_EXTRA,
    INTEGRATORS,
    LEAVE_DISTANCE,
    LGVI_STEP_DIVISOR,
    METHODS,
    PAPER_EPSILON,
    PAPER_POINTS,
    PAPER_SIGMA,
    PAPER_VARSIGMA_FOCUS,
    PAPER_VARSIGMA_SADDLE,
    WINDOW_RATES,
    Points,
    focus_points,
    manifold_scenario,
    saddle_points,
    snapshot_times,
)
from pdav.errors import IntegrationError, ParameterError
from pdav.model.closed_loop import LoopArrays, loop_arrays
from pdav.model.params import MAX_STEPS, Scenario, integrator_name
from pdav.model.time_scales import time_scale
from pdav.so3_array import orthogonality_error

__all__ = [
    "MAX_ANGLE_PER_STEP",
    "Approach",
    "Flow",
    "UnresolvedFlowError",
    "flow",
    "resolved_flow",
    "Study",
    "study",
]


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


class UnresolvedFlowError(IntegrationError):
    """A flow turned more than :data:`MAX_ANGLE_PER_STEP` per step; ``angle`` (rad) is how
    much it did."""

    def __init__(self, angle: float, message: str) -> None:
        super().__init__(message)
        self.angle = angle

    def __reduce__(self):  # pickles as itself (issue 27, item 10)
        return (type(self), (self.angle, str(self)))


#: a flow refused as unresolved at the default step is rerun with a step that turns it about
#: this much per step, at most this many times. The LGVI is second order: measured on the
#: paper's backward flows its error in q is 5e-3 at 0.04 rad per step and 8e-2 at 0.16
#: (docs/manifold.md), so about 3e-2 at 0.1, for flows the figures show qualitatively (they
#: wrap around the sphere); half the steps of 0.05, where a custom vehicle's report spent
#: most of its time
RETRY_ANGLE, RETRIES = 0.1, 3


def resolved_flow(model: Scenario, R0: np.ndarray, w0: np.ndarray, duration: float, h: float, **kw) -> Flow:
    """:func:`flow` at step ``h``, rerun with a shorter step (to :data:`RETRY_ANGLE` per step)
    where the flow turns too fast for it: a backward flow's ``|omega|`` grows like
    ``exp(gamma t)`` once it leaves the equilibrium's neighbourhood, and how far depends on
    the vehicle (the paper's to 33 times its spin at 0.045 s, a slow sensor head's to 360
    times at its 2.81 s), so no step fixed in advance fits every scenario."""
    for _ in range(RETRIES):
        try:
            return flow(model, R0, w0, duration, h=h, **kw)
        except UnresolvedFlowError as e:
            h = h * min(0.5, RETRY_ANGLE / e.angle)
            if abs(duration) / h > MAX_STEPS:
                raise
    return flow(model, R0, w0, duration, h=h, **kw)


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
        raise UnresolvedFlowError(
            angle,
            f"the {integrator} flow is not resolved: |omega| reached {float(wmax):.3g} rad/s, "
            f"{angle:.2g} rad per step of {abs(h_eff):g} s; shorten the horizon or the step",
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
    start_h: float | None = None,
) -> Study:
    """Backward flow ``phi^{-t_max}`` of the sampled points, the forward check from its
    end points and the forward flow from the points themselves (both over ``t_forward``).

    ``which``: ``"antipodal"`` (eq:elocs) or ``"desired"`` (eq:deslocs). Defaults: ``t_max``
    the last snapshot of Fig. 3 (0.045 s) or Fig. 5 (0.025 s); ``t_forward = t_max +
    0.05 s`` (long enough to settle at the desired equilibrium, whose slowest true exponent
    is ``-gamma``); each for the paper's gains, and for others scaled by the rate the window
    is about (:data:`WINDOW_RATES`, :mod:`pdav.model.time_scales`: a slow sensor head's
    Fig. 3 window is 2.81 s). ``start_h``: with the default step, the step the backward
    flow tries first where a study of the same scenario found the default too coarse.
    ``h`` defaults to the scenario step for RKMK4 and a quarter of it for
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
        t_max = snapshot_times(sc, which)[-1] if t_max is None else t_max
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
        t_max = snapshot_times(sc, which)[-1] if t_max is None else t_max
    else:
        raise ParameterError("equilibrium", which, "must be 'antipodal' or 'desired'")
    if not (math.isfinite(t_max) and t_max > 0.0):
        raise ParameterError("t_max", t_max, "must be a positive time in s")
    if t_forward is None:
        t_forward = t_max + FORWARD_EXTRA * time_scale(sc.gains, WINDOW_RATES["forward"])
    if not (math.isfinite(t_forward) and t_forward > 0.0):
        raise ParameterError("t_forward", t_forward, "must be a positive time in s")
    integrator = integrator_name(integrator, INTEGRATORS)
    given_h = h is not None
    if h is None:
        h = sc.integrator.step / (LGVI_STEP_DIVISOR if integrator == "lgvi" else 1)
    for name, t in (("t_max", t_max), ("t_forward", t_forward)):  # refused before allocating (issue 11)
        if t / h > MAX_STEPS:
            raise ParameterError(name, t, f"gives {t / h:.3g} steps of {h:g} s; the limit is {MAX_STEPS:.0e}")
    # a step the user gave is used as it is (and refused if unresolved); the default adapts
    run = partial(flow if given_h else resolved_flow, sc, integrator=integrator, max_samples=max_samples)

    def shorter(x: float | None) -> float:  # a step found shorter than the default, else it
        return x if not given_h and x is not None and x < 0.99 * h else h

    back = run(pts.R, pts.w, -t_max, h=shorter(start_h))
    # the forward check starts where the backward flow ended, turning as fast: at its step
    fwd_b = run(back.R[:, -1], back.w[:, -1], t_forward, h=shorter(abs(back.h)))
    fwd_s = run(pts.R, pts.w, t_forward, h=h)
    return Study(manifold_scenario(sc), pts, float(t_max), float(t_forward), back, fwd_b, fwd_s)
