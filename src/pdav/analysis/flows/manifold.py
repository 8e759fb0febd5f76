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
from functools import partial
from typing import Any

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np

from pdav.analysis.flows.manifold_flow import MAX_ANGLE_PER_STEP, Approach, Flow, Study, flow, study
from pdav.analysis.flows.manifold_observations import (
    observations,
    spiral_pitch,
)
from pdav.analysis.flows.manifold_points import (
    FIG3_TIMES,
    FIG5_TIMES,
    INTEGRATORS,
    LEAVE_DISTANCE,
    LGVI_STEP_DIVISOR,
    METHODS,
    PAPER_EPSILON,
    PAPER_POINTS,
    PAPER_SIGMA,
    PAPER_VARSIGMA_FOCUS,
    PAPER_VARSIGMA_SADDLE,
    SPIN_VECTORS,
    Points,
    focus_points,
    manifold_scenario,
    saddle_points,
    snapshot_times,
    state_from_x,
    theta_grid,
    unstable_split,
)
from pdav.analysis.flows.manifold_shooting import Shooting, refine_points
from pdav.analysis.linear.linearize import frozen_eigen
from pdav.errors import ParameterError
from pdav.integrate.batch import dmet
from pdav.model.equilibria import equilibrium
from pdav.model.params import Scenario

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
    "snapshot_times",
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

    ``step``: the backward flow's step (s), ``forward_step`` the forward flows' (the default
    step is shortened where a flow turns too fast for it: ``manifold_flow.resolved_flow``);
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
    forward_step: float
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
            "forward_step": self.forward_step,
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


def _finite_median(x: np.ndarray) -> float:
    """The median of the finite entries (NaN: a flow that never left has no leaving time),
    NaN when there are none, without numpy's all-NaN warning reaching the terminal."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else math.nan


def _comparison(pts: Points, a: Approach, lim: dict) -> Comparison:
    un = np.maximum(np.nan_to_num(pts.unstable_norm), lim["rate_floor"])
    return Comparison(
        unstable_component=pts.unstable_norm,
        min_distance_to_saddle=a.min_distance_to_saddle,
        time_of_min_distance=a.time_of_min_distance,
        time_leaving_saddle=a.time_leaving_saddle,
        predicted_time_leaving=np.log(LEAVE_DISTANCE / un) / lim["unstable_exponent_true"],
        final_distance_to_desired=a.final_distance_to_desired,
        median_time_leaving=_finite_median(a.time_leaving_saddle),
        median_min_distance=_finite_median(a.min_distance_to_saddle),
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
        forward_step=max(abs(st.forward_from_sample.h), abs(st.forward_from_backward.h)),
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

    data: dict[str, tuple[tuple[str, ...], np.ndarray, dict[str, str]]] = {}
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
    run = partial(
        study, sc, t_max=t_max, t_forward=t_forward, integrator=integrator, h=h, spin_vector=spin_vector
    )
    st = run(which, method, n_points)
    other = None
    extra = {}
    if which == "antipodal":
        # the same scenario and horizon: start from the backward step the first study found
        other = run(which, "true" if method == "paper" else "paper", n_points, start_h=abs(st.backward.h))
        if shoot > 0.0:
            true = st if method == "true" else other
            hh = abs(true.backward.h)
            sh = refine_points(sc, true.points, shoot, integrator=integrator, h=hh)
            fwd = flow(sc, sh.points.R, sh.points.w, true.t_forward, h=hh, integrator=integrator)
            extra["true+shooting"] = (sh.points, fwd)
    return ManifoldAnalysis(st, summarize(st, other, observations(st), extra))
