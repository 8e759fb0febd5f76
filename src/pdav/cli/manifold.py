"""``pdav manifold``: flow close to the saddle's stable manifold or into the desired focus."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario
from pdav.cli._output import publish, table
from pdav.errors import ParameterError
from pdav.io.output import write_netcdf

__all__ = ["manifold_command"]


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
    integrator: Literal["lgvi", "rkmk4", "rk4"] = typer.Option(
        "lgvi", "--integrator", help="lgvi (Lie group variational) or rkmk4 (rk4: the old name of rkmk4)."
    ),
    step: float | None = typer.Option(
        None, "--step", help="Integration step (s); default the scenario's (a quarter of it for lgvi)."
    ),
    spin_vector: Literal["v4", "v3"] = typer.Option(
        "v4", "--spin-vector", help="eq:elocs' third vector: v4 (default) or the printed v3."
    ),
    shoot: float = typer.Option(
        0.0,
        "--shoot",
        help="Saddle only: also move the true-subspace points onto the stable manifold W^s by "
        "shooting over this horizon (s; 0 = off); their forward flows are reported as "
        "'true+shooting' beside 'paper' and 'true'.",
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
    if equilibrium == "desired" and method == "true":
        raise ParameterError(
            "--method",
            method,
            "applies to --equilibrium antipodal only: the true stable subspace is a saddle "
            "construction, and the desired equilibrium is stable in every direction",
        )
    if equilibrium == "desired" and shoot > 0.0:
        raise ParameterError("--shoot", shoot, "applies to --equilibrium antipodal only (the saddle)")
    from pdav.analysis.flows import manifold as mf

    sc = get_scenario(scenario)
    console = Console(stderr=True)
    with console.status(f"integrating {points} points ({integrator})"):
        run = mf.analyse(
            sc,
            equilibrium,
            method,
            points,
            t_max=t_max,
            t_forward=t_forward,
            integrator=integrator,
            h=step,
            spin_vector=spin_vector,
            shoot=shoot,
        )
    st, summary = run.study, run.summary

    def write(stage: Path) -> list[str]:
        from pdav.plots.manifold import manifold_figures

        with console.status("writing figures"):
            write_netcdf(mf.flows_dataset(st), stage / "flows.nc")
            return manifold_figures(st, stage)

    def render(con) -> None:
        rows = [
            (
                f"{tr.theta:.3f}",
                f"{tr.unstable_component:.3g}",
                f"{tr.forward_from_sample.min_distance_to_saddle:.3g}",
                f"{tr.forward_from_sample.time_of_min_distance:.4f}",
                f"{tr.forward_from_sample.time_leaving_saddle:.4f}",
                f"{tr.forward_from_sample.final_distance_to_desired:.3g}",
                f"{tr.forward_from_backward.min_distance_to_saddle:.3g}",
            )
            for tr in summary.trajectories
        ]
        cols = ["theta (rad)", "|x_u|", "fwd d_min", "t_min (s)", "t_leave (s)", "final d_des", "check d_min"]
        con.print(
            table(
                f"pdav manifold: {equilibrium}, {method}, {summary.integrator}, t_max {st.t_max:g} s",
                [(c, "right") for c in cols],
                rows,
            )
        )
        con.print(
            "|x_u|: size of the point's component along the true unstable subspace; d: the distance "
            "eq:dmet (mixes Psi, dimensionless, with |omega - omega_d| in rad/s) to the saddle "
            "(-q_d, -omega_d) or to the desired equilibrium (d_des); fwd: forward flow from the point; "
            "check: forward flow from the backward flow's end point",
        )
        if summary.comparison:
            for name, c in summary.comparison.items():
                con.print(
                    f"{name}: median time leaving {c.median_time_leaving:.4f} s, "
                    f"median min distance {c.median_min_distance:.3g}"
                )
            lim = summary.precision_limit
            assert lim is not None  # computed with the comparison (the antipodal saddle's)
            con.print(f"double-precision limit on the stay: {lim['max_time_near_saddle']:.4f} s")

    publish(run, out, write=write, json_file="manifold.json", files="names", json_=json_, render=render)
