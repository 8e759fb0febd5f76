"""``pdav manifold``: flow close to the saddle's stable manifold or into the desired focus."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, emit, get_scenario
from pdav.errors import ParameterError
from pdav.io.output import atomic_write_text, dumps_json, staged_output, write_netcdf

__all__ = ["manifold_command", "flows_dataset", "manifold_figures"]


def flows_dataset(st):
    """The three flows of a study as an xarray Dataset (dims ``point``, ``sample``)."""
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


def manifold_figures(st, stage: Path) -> list[str]:
    """Write the study's PNG and HTML figures into ``stage``; returns the folder's file names."""
    from pdav.analysis.manifold import FIG3_TIMES, FIG5_TIMES, LEAVE_DISTANCE
    from pdav.plots import sphere

    anti = st.points.equilibrium == "antipodal"
    # look at the equilibrium the points start from, then from the opposite side
    views = ((-35.0, -60.0), (35.0, 120.0)) if anti else ((35.0, -60.0), (-35.0, 120.0))
    snaps = [s for s in (FIG3_TIMES[:4] if anti else FIG5_TIMES[:4]) if s <= st.t_max]
    b, fs, fb = st.backward, st.forward_from_sample, st.forward_from_backward
    tag = "saddle" if anti else "focus"
    name = f"{st.points.method}, {b.integrator}"
    sphere.sphere_png(
        stage / f"{tag}_backward.png",
        b.t,
        b.q,
        b.spin,
        snaps,
        views=views,
        title=f"backward flow phi^-t from points near the {tag} ({name})",
    )
    sphere.sphere_png(
        stage / f"{tag}_forward_from_sample.png",
        fs.t,
        fs.q,
        fs.spin,
        (),
        views=views,
        title=f"forward flow phi^t from the sampled points ({name})",
    )
    sphere.sphere_png(
        stage / f"{tag}_forward_from_backward.png",
        fb.t,
        fb.q,
        fb.spin,
        (),
        views=views,
        title=f"forward check phi^t from phi^-t_max of the points ({name})",
    )
    sphere.distance_png(
        stage / f"{tag}_distance.png",
        fs.t,
        fs.d_saddle,
        threshold=LEAVE_DISTANCE,
        label="d to (-q_d, -omega_d)",
        title=f"eq:dmet, forward from the samples ({name})",
    )
    sphere.distance_png(
        stage / f"{tag}_distance_desired.png",
        fs.t,
        fs.d_desired,
        label="d to (q_d, omega_d)",
        title=f"eq:dmet, forward from the samples ({name})",
    )
    sphere.sphere_html(stage / f"{tag}_backward.html", b.q, b.spin, title=f"backward flow ({name})")
    sphere.sphere_html(
        stage / f"{tag}_forward_from_sample.html",
        fs.q,
        fs.spin,
        title=f"forward flow from the samples ({name})",
    )
    return sorted(p.name for p in stage.iterdir())


@app.command("manifold")
def manifold_command(
    scenario: Path | None = ScenarioOption,
    equilibrium: Literal["antipodal", "desired"] = typer.Option(
        "antipodal",
        "--equilibrium",
        help="Sample near the antipodal saddle (eq:elocs) or the desired focus (eq:deslocs).",
    ),
    method: Literal["paper", "true"] = typer.Option(
        "paper", "--method", help="Saddle only: the paper's frozen eigenvectors, or the true stable subspace."
    ),
    points: int = typer.Option(10, "--points", min=1, help="Number of points on the theta grid."),
    t_max: float | None = typer.Option(None, "--t-max", help="Backward horizon (s); default 0.045 / 0.025."),
    t_forward: float | None = typer.Option(
        None, "--t-forward", help="Forward horizon (s); default t_max + 0.05."
    ),
    integrator: Literal["lgvi", "rk4"] = typer.Option("lgvi", "--integrator", help="LGVI or RKMK4."),
    step: float | None = typer.Option(
        None, "--step", help="Integration step (s); default the scenario's (a quarter of it for lgvi)."
    ),
    spin_vector: Literal["v4", "v3"] = typer.Option(
        "v4", "--spin-vector", help="eq:elocs' third vector: v4 (default) or the printed v3."
    ),
    shoot: float = typer.Option(
        0.0,
        "--shoot",
        help="Saddle only: also refine the true points onto W^s by shooting over this "
        "horizon (s; 0 = off) and report their forward flows under comparison.'true+shooting'.",
    ),
    out: Path | None = typer.Option(None, "--out", help="Write JSON, NetCDF, PNG and HTML here."),
    json_: bool = JsonOption,
) -> None:
    """Backward and forward flows near the PDAV equilibria, with eq:dmet statistics."""
    check_out(out)
    if step is not None and not (math.isfinite(step) and step > 0.0):
        raise ParameterError("--step", step, "must be a positive, finite integration step in s")
    if not (math.isfinite(shoot) and shoot >= 0.0):
        raise ParameterError("--shoot", shoot, "must be a finite shooting horizon >= 0 s (0 = off)")
    from pdav.analysis import manifold as mf

    sc = get_scenario(scenario)
    console = Console(stderr=True)
    kw = dict(t_max=t_max, t_forward=t_forward, integrator=integrator, h=step, spin_vector=spin_vector)
    with console.status(f"integrating {points} points ({integrator})"):
        st = mf.study(sc, equilibrium, method, points, **kw)
        other = None
        if equilibrium == "antipodal":
            other = mf.study(sc, equilibrium, "true" if method == "paper" else "paper", points, **kw)
        obs = mf.observations(st)
        extra = {}
        if equilibrium == "antipodal" and shoot > 0.0:
            true = st if method == "true" else other
            sh = mf.refine_points(sc, true.points, shoot, integrator=integrator, h=abs(true.backward.h))
            fwd = mf.flow(
                sc, sh.points.R, sh.points.w, true.t_forward, h=abs(true.backward.h), integrator=integrator
            )
            extra["true+shooting"] = (sh.points, fwd)
    summary = mf.summarize(st, other, obs, extra)
    if out is not None:
        with console.status("writing figures"), staged_output(out) as stage:
            write_netcdf(flows_dataset(st), stage / "flows.nc")
            files = manifold_figures(st, stage)
            summary["files"] = sorted(files + ["manifold.json"])
            atomic_write_text(stage / "manifold.json", dumps_json(summary) + "\n")
        console.print(f"wrote {len(summary['files'])} files to {out}")
    if json_:
        emit(dumps_json(summary))
        return
    table = Table(title=f"pdav manifold: {equilibrium}, {method}, {integrator}, t_max {st.t_max:g} s")
    for col in ("theta", "|x_u|", "fwd d_min", "t_min", "t_leave", "final d_des", "check d_min"):
        table.add_column(col, justify="right")
    for tr in summary["trajectories"]:
        fs, fb = tr["forward_from_sample"], tr["forward_from_backward"]
        table.add_row(
            f"{tr['theta']:.3f}",
            f"{tr['unstable_component']:.3g}",
            f"{fs['min_distance_to_saddle']:.3g}",
            f"{fs['time_of_min_distance']:.4f}",
            f"{fs['time_leaving_saddle']:.4f}",
            f"{fs['final_distance_to_desired']:.3g}",
            f"{fb['min_distance_to_saddle']:.3g}",
        )
    Console().print(table)
    if "comparison" in summary:
        for name, c in summary["comparison"].items():
            Console().print(
                f"{name}: median time leaving {c['median_time_leaving']:.4f} s, "
                f"median min distance {c['median_min_distance']:.3g}"
            )
        lim = summary["precision_limit"]
        Console().print(f"double-precision limit on the stay: {lim['max_time_near_saddle']:.4f} s")
