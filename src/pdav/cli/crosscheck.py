"""``pdav crosscheck``: the scenario in an independent engine (MuJoCo) and in pdav."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table

__all__ = ["crosscheck_command"]


@app.command("crosscheck")
def crosscheck_command(
    engine: Literal["mujoco"] = typer.Option(..., "--engine", help="The other engine: mujoco."),
    scenario: Path | None = ScenarioOption,
    duration: float | None = typer.Option(
        None, "--duration", help="Seconds of the manoeuvre to run (default: all of it)."
    ),
    out: Path | None = typer.Option(None, "--out", help="Write crosscheck.nc and summary.json here."),
    json_: bool = JsonOption,
) -> None:
    """Run the closed loop in MuJoCo (eq:u at every RK4 stage) and in pdav; compare them."""
    check_out(out)
    from pdav.interop.crosscheck import TRACKING, crosscheck
    from pdav.interop.mujoco import require_mujoco
    from pdav.io.output import write_netcdf

    require_mujoco()  # before any work: without it, one line saying how to install it
    sc = get_scenario(scenario)
    console = Console(stderr=True)
    with progress_bar(console, "s") as bar:
        task = bar.add_task(f"pdav and {engine}", total=duration or sc.reference.duration)
        res = crosscheck(sc, engine, duration=duration, progress=lambda d, t: bar.update(task, completed=d))

    def write(stage: Path) -> list[str]:
        write_netcdf(res.to_xarray(), stage / "crosscheck.nc")
        return ["crosscheck.nc"]

    def render(con) -> None:
        rows = [
            ("max |R_" + engine + " - R_pdav| (entry)", f"{res.max_rotation_difference:.3g}", ""),
            ("max |omega_" + engine + " - omega_pdav| (rad/s)", f"{res.max_omega_difference:.3g}", ""),
        ]
        for key, (unit, what) in TRACKING.items():
            rows.append(
                (f"{what} ({unit})", f"{res.tracking['pdav'][key]:.7g}", f"{res.tracking[engine][key]:.7g}")
            )
        rows += [
            (
                "SO(3) drift |R^T R - I|",
                f"{res.orthogonality['pdav']:.3g}",
                f"{res.orthogonality[engine]:.3g}",
            ),
            ("wall time (s)", f"{res.wall_time['pdav']:.3g}", f"{res.wall_time[engine]:.3g}"),
        ]
        title = f"pdav crosscheck --engine {engine} ({engine} {res.engine_version}, "
        title += f"{res.steps} steps of {res.step:g} s)"
        con.print(table(title, ["quantity", ("pdav", "right"), (engine, "right")], rows))

    publish(res, out, write=write, json_file="summary.json", json_=json_, render=render)
