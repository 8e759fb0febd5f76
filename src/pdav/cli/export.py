"""``pdav export c``: the scenario's controller as C99 for the flight computer (issue 23)."""

from __future__ import annotations

from pathlib import Path

import typer

from pdav.cli._app import JsonOption, ScenarioOption, _App, app, check_out, get_scenario
from pdav.cli._output import publish, table

__all__ = ["export_app", "export_c_command", "export_mjcf_command"]

export_app = _App(name="export", help="Export the scenario's controller for a vehicle.", no_args_is_help=True)
app.add_typer(export_app, name="export")


@export_app.command("c")
def export_c_command(
    scenario: Path | None = ScenarioOption,
    out: Path = typer.Option(..., "--out", help="Folder for pdav_controller.h and pdav_controller.c."),
    json_: bool = JsonOption,
) -> None:
    """Write the controller (eq:u, double and float) and the reference as dependency-free C99."""
    check_out(out)
    from pdav.io.output import atomic_write_text
    from pdav.io.scenario import scenario_digest
    from pdav.model.c_controller import controller_c

    sc = get_scenario(scenario)
    code = controller_c(sc, scenario_digest(sc))

    def write(stage: Path) -> list[str]:
        atomic_write_text(stage / "pdav_controller.h", code.header)
        atomic_write_text(stage / "pdav_controller.c", code.source)
        return ["pdav_controller.h", "pdav_controller.c"]

    def render(con) -> None:
        rows = [
            ("functions", "pdav_control, pdav_control_f32, pdav_reference"),
            ("scenario digest", (code.scenario_digest or "")[:16]),
            ("lines of C", str(code.to_dict()["lines"])),
            ("compile with", "cc -std=c99 -O2 -c pdav_controller.c (only <math.h>; link -lm)"),
            ("porting guide", "docs/embedded.md"),
        ]
        con.print(table("pdav export c", ["item", "value"], rows))

    publish(code, out, write=write, json_=json_, render=render)


@export_app.command("mjcf")
def export_mjcf_command(
    scenario: Path | None = ScenarioOption,
    out: Path = typer.Option(..., "--out", help="Folder for plant.xml."),
    json_: bool = JsonOption,
) -> None:
    """Write the plant as MuJoCo's MJCF: a ball joint at the pivot, the centre-of-mass inertia."""
    check_out(out)
    from pdav.interop.mjcf import mjcf_model
    from pdav.io.output import atomic_write_text
    from pdav.io.scenario import scenario_digest

    sc = get_scenario(scenario)
    mjcf = mjcf_model(sc, scenario_digest(sc))

    def write(stage: Path) -> list[str]:
        atomic_write_text(stage / "plant.xml", mjcf.xml)
        return ["plant.xml"]

    def render(con) -> None:
        friction = "joint damping" if mjcf.damping is not None else "applied by pdav.interop.mujoco"
        rows = [
            ("model", "ball joint at the pivot; <inertial> at the centre of mass (J_com, m)"),
            ("timestep, integrator", f"{mjcf.timestep:g} s, RK4"),
            ("friction", friction),
            ("applied by the adapter", "eq:u, thrust and propeller torque (pdav.interop.mujoco)"),
            ("check it", "pdav crosscheck --engine mujoco"),
        ]
        con.print(table("pdav export mjcf", ["item", "value"], rows))

    publish(mjcf, out, write=write, json_=json_, render=render)
