"""The figures of a flow study near an equilibrium (the paper's Figs. 3-5).

:func:`manifold_figures` writes, for a :class:`pdav.analysis.flows.manifold` study, the backward
flow (snapshots, both sides of S^2 and, for the focus study, the paper's Fig. 5e detail near
``-q_d``), the forward flows, the two eq:dmet distance plots and interactive HTML, each PNG
with its caption embedded (:func:`pdav.plots.caption`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pdav.plots import sphere
from pdav.plots._common import save_png

__all__ = ["manifold_figure_set", "manifold_figures", "DETAIL_HALF_WIDTH"]

#: half-width of the Fig. 5e detail around -q_d (units of the sphere's radius): the backward
#: paths from eq:deslocs spend about half of the paper's horizon within 0.05 of -q_d, where
#: they loop around it; 0.08 shows those loops and where they come in from.
DETAIL_HALF_WIDTH = 0.08


def _median_ms(x) -> str:
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    return f"{1e3 * float(np.median(np.abs(a))):.2f} ms" if a.size else "never"


def manifold_figure_set(st) -> dict[str, Figure]:
    """The study's figures, ``file name -> matplotlib Figure`` (each with its caption)."""
    from pdav.analysis.flows.manifold import LEAVE_DISTANCE, snapshot_times

    anti = st.points.equilibrium == "antipodal"
    # look at the equilibrium the points start from, then from the opposite side
    views = ((-35.0, -60.0), (35.0, 120.0)) if anti else ((35.0, -60.0), (-35.0, 120.0))
    snaps = [s for s in snapshot_times(st.scenario, st.points.equilibrium)[:4] if s <= st.t_max]
    b, fs, fb = st.backward, st.forward_from_sample, st.forward_from_backward
    tag = "saddle" if anti else "focus"
    where = "the antipodal saddle (-q_d, -omega_d)" if anti else "the desired equilibrium (q_d, omega_d)"
    name = f"{st.points.method}, {b.integrator}"
    n = b.q.shape[0]
    spin = float(st.scenario.reference.spin)
    spin_lo, spin_hi = float(np.nanmin(b.spin)), float(np.nanmax(b.spin))
    figs: dict[str, Figure] = {}
    figs[f"{tag}_backward.png"] = sphere.sphere_panels(
        b.t,
        b.q,
        b.spin,
        snaps,
        views=views,
        title=f"backward flow phi^-t from {n} points near {where} ({name})",
        detail=None if anti else ((0.0, 0.0, -1.0), DETAIL_HALF_WIDTH),
        caption=(
            f"Integrated backward from {n} points near {where}, the paths spiral away "
            + ("and wrap around the sphere" if anti else "past the equator, loop around -q_d (detail panel)")
            + f" within {abs(b.t[-1]):.4g} s, the spin omega . e3 ranging from {spin_lo:.0f} to "
            f"{spin_hi:.0f} rad/s (colour)."
        ),
    )
    a = fs.approach
    figs[f"{tag}_forward_from_sample.png"] = sphere.sphere_panels(
        fs.t,
        fs.q,
        fs.spin,
        (),
        views=views,
        title=f"forward flow phi^t from the {n} sampled points near {where} ({name})",
        caption=(
            f"Forward from the sampled points near {where}, every path ends near q_d (final eq:dmet to the "
            f"desired equilibrium at most {np.nanmax(a.final_distance_to_desired):.2g})."
        ),
    )
    figs[f"{tag}_forward_from_backward.png"] = sphere.sphere_panels(
        fb.t,
        fb.q,
        fb.spin,
        (),
        views=views,
        title=f"forward check: phi^t from phi^-t_max of the {n} points ({name})",
        caption=(
            f"Flowed forward again, the end points of the backward flow come back to "
            f"{np.nanmedian(fb.approach.final_distance_to_desired):.2g} (median eq:dmet) from the desired "
            "equilibrium"
            + (
                " and not to the saddle: the unstable direction amplifies rounding, so the check cannot "
                "return there."
                if anti
                else "."
            )
        ),
    )
    theta = np.asarray(st.points.theta, dtype=float)
    figs[f"{tag}_distance.png"] = sphere.distance_figure(
        fs.t,
        fs.d_saddle,
        threshold=LEAVE_DISTANCE,
        label="d to the saddle (-q_d, -omega_d)",
        title=f"{tag} study: distance to the SADDLE along the forward flow ({name})",
        values=theta,
        values_label="sampling angle vartheta of the point (rad)",
        caption=(
            f"eq:dmet to the saddle along the forward flow from the {n} points near {where}: closest "
            f"approach {np.nanmedian(a.min_distance_to_saddle):.2g} (median)"
            + (
                f", d back above {LEAVE_DISTANCE:g} after {_median_ms(a.time_leaving_saddle)}"
                if np.any(np.isfinite(a.time_leaving_saddle))
                else ""
            )
            + f", ending at {np.nanmedian(a.final_distance_to_saddle):.4g}: d adds the dimensionless Psi "
            f"(at most 2) to a rate difference in rad/s, which is 2 |omega_d| = {2 * abs(spin):g} rad/s "
            "once a path has reached the desired equilibrium."
        ),
    )
    figs[f"{tag}_distance_desired.png"] = sphere.distance_figure(
        fs.t,
        fs.d_desired,
        label="d to the desired (q_d, omega_d)",
        title=f"{tag} study: distance to the DESIRED equilibrium along the forward flow ({name})",
        values=theta,
        values_label="sampling angle vartheta of the point (rad)",
        caption=(
            f"eq:dmet to the desired equilibrium along the forward flow from the {n} points near {where}: "
            f"it falls to {np.nanmedian(a.final_distance_to_desired):.2g} (median) by t = {fs.t[-1]:.3g} s "
            "(d adds the dimensionless Psi to a rate in rad/s)."
        ),
    )
    return figs


def manifold_figures(st, stage: str | Path, *, html: bool = True) -> list[str]:
    """Write the study's PNG (and, with ``html``, HTML) figures into ``stage`` (created if
    missing), captions embedded in the PNGs; returns the folder's file names."""
    stage = Path(stage)
    stage.mkdir(parents=True, exist_ok=True)
    for name, fig in manifold_figure_set(st).items():
        save_png(fig, stage / name, dpi=130)
    b, fs = st.backward, st.forward_from_sample
    tag = "saddle" if st.points.equilibrium == "antipodal" else "focus"
    name = f"{st.points.method}, {b.integrator}"
    if html:
        sphere.sphere_html(stage / f"{tag}_backward.html", b.q, b.spin, title=f"backward flow ({name})")
        sphere.sphere_html(
            stage / f"{tag}_forward_from_sample.html",
            fs.q,
            fs.spin,
            title=f"forward flow from the samples ({name})",
        )
    return sorted(p.name for p in stage.iterdir())
