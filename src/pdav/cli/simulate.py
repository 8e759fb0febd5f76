"""``pdav simulate``: the paper's tracking manoeuvre (Fig. 2) or any scenario."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Literal

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table
from pdav.errors import ParameterError
from pdav.io.output import write_netcdf
from pdav.model.params import Integrator, ReferenceKind, Scenario

__all__ = ["simulate_command", "apply_overrides"]


def apply_overrides(
    sc: Scenario,
    reference: ReferenceKind | None = None,
    segment_duration: float | None = None,
    step: float | None = None,
) -> Scenario:
    """The scenario with the command-line overrides applied (validated like the file)."""
    ref = sc.reference
    if reference is not None:
        ref = dataclasses.replace(ref, kind=reference)
    if segment_duration is not None:
        ref = ref.with_segment_duration(segment_duration)
    integ = sc.integrator
    if step is not None:
        try:
            integ = Integrator(**{**dataclasses.asdict(integ), "step": step})
        except ParameterError as e:
            raise ParameterError(
                "--step",
                step,
                f"{e.rule}; pick a step that divides the sample interval "
                f"1/sample_rate = {1.0 / integ.sample_rate:g} s",
            ) from None
    return dataclasses.replace(sc, reference=ref, integrator=integ)


@app.command("simulate")
def simulate_command(
    scenario: Path | None = ScenarioOption,
    reference: Literal["paper", "consistent"] | None = typer.Option(
        None, "--reference", help="Reference kind: 'paper' (literal) or 'consistent'."
    ),
    segment_duration: float | None = typer.Option(
        None, "--segment-duration", help="Duration of every pointing segment (s)."
    ),
    step: float | None = typer.Option(None, "--step", help="Fixed integration step (s)."),
    out: Path | None = typer.Option(None, "--out", help="Write NetCDF, JSON and Fig. 2 PNGs here."),
    controller: Literal["pdav", "c", "c32"] = typer.Option(
        "pdav",
        "--controller",
        help="Where eq:u comes from in the sampled loop: pdav's model, or its C export "
        "('pdav export c') compiled in double (c) or float (c32), flown beside pdav's.",
    ),
    json_: bool = JsonOption,
) -> None:
    """Simulate the closed-loop PDAV tracking manoeuvre and report the paper's metrics."""
    check_out(out)
    from pdav.analysis.tracking.metrics import spectra, tracking_summary
    from pdav.integrate.simulate import simulate

    sc = apply_overrides(get_scenario(scenario), reference, segment_duration, step)
    if controller != "pdav":
        if sc.implementation is None:
            raise ParameterError(
                "--controller", controller,
                "the C controller flies the sampled loop: give a scenario with an [implementation] "
                "section (its sample_rate, Hz)",
            )  # fmt: skip
        return _in_loop(sc, controller, out, json_)
    if sc.implementation is not None:  # the scenario's hardware: the sampled loop
        return _sampled(sc, out, json_)
    console = Console(stderr=True)
    with progress_bar(console, "s") as bar:
        task = bar.add_task("integrating", total=sc.reference.duration)
        res = simulate(sc, progress=lambda done, total: bar.update(task, completed=done), loop="continuous")
    spec = spectra(res)
    summary = tracking_summary(res, spec)

    def write(stage: Path) -> list[str]:
        from pdav.plots.tracking import fig2_panels

        write_netcdf(res.to_xarray(), stage / "simulation.nc")
        return ["simulation.nc", *(p.name for p in fig2_panels(res, spec, stage))]

    def render(con) -> None:
        rows = [
            ("max pointing error Psi% (%)", f"{summary.max_pointing_error_percent:.6g}"),
            ("max spin error |e_omega3| (rad/s)", f"{summary.max_spin_error:.6g}"),
            ("max torque |u| (N m)", f"{summary.max_torque:.6g}"),
            ("max |u1|, |u2|, |u3| (N m)", ", ".join(f"{c:.4g}" for c in summary.max_torque_components)),
            ("SO(3) drift max |R^T R - I|", f"{summary.orthogonality_error:.3g}"),
            ("steps", str(summary.steps)),
            ("step (s)", f"{summary.step:g}"),
            ("duration (s)", f"{summary.duration:g}"),
            ("wall time (s)", f"{summary.wall_time:.3g}"),
        ]
        for name, s in summary.spectra.items():
            if s is not None:
                peaks = ", ".join(f"{p.hz:.2f}" for p in s.peaks[:3]) or "none above the floor"
                rows.append((f"strongest lines of {name} (Hz)", f"{peaks} (bin {s.resolution_hz:.3f})"))
        con.print(table("pdav simulate", ["metric", ("value", "right")], rows))

    publish(summary, out, write=write, json_file="summary.json", json_=json_, render=render)


def _sampled(sc: Scenario, out: Path | None, json_: bool) -> None:
    """``pdav simulate`` on a scenario with ``[implementation]``: the sampled loop
    (zero-order hold, delay, actuator, gyro; docs/implementation.md), its metrics at the
    sample instants."""
    from pdav.analysis.sampled.sampled_summary import sampled_summary
    from pdav.integrate.sampled_loop import simulate_sampled

    res = simulate_sampled(sc)
    summary = sampled_summary(res)

    def write(stage: Path) -> list[str]:
        from pdav.plots.sampled_run import write_sampled_run_figure

        write_netcdf(res.to_xarray(), stage / "sampled.nc")
        return ["sampled.nc", write_sampled_run_figure(res, stage).name]

    def render(con) -> None:
        s = summary

        def v(x: float, fmt: str = ".6g") -> str:  # a diverged run has no maximum to show
            return format(x, fmt) if math.isfinite(x) else "unbounded (diverged)"

        rows = [
            ("loop", f"sampled at {s.sample_rate_hz:g} Hz, delay {s.delay_s:g} s"),
            ("max pointing error Psi% (%)", v(s.max_pointing_error_percent)),
            ("final pointing error Psi% (%)", v(s.final_pointing_error_percent)),
            ("max spin error |e_omega3| (rad/s)", v(s.max_spin_error)),
            ("max torque on the body |tau| (N m)", v(s.max_torque)),
            ("max |tau1|, |tau2|, |tau3| (N m)", ", ".join(v(c, ".4g") for c in s.max_torque_components)),
            (
                "max |u1|, |u2|, |u3| commanded (N m)",
                ", ".join(v(c, ".4g") for c in s.max_command_components),
            ),
            ("diverged", f"YES, at t = {s.diverged_at_s:.6g} s" if s.diverged else "no"),
            ("SO(3) drift max |R^T R - I|", f"{s.orthogonality_error:.3g}"),
            ("samples x RKMK4 steps each", f"{s.samples} x {s.steps_per_sample}"),
            ("duration (s)", f"{s.duration:g}"),
            ("wall time (s)", f"{s.wall_time:.3g}"),
        ]
        con.print(table("pdav simulate (sampled loop)", ["metric", ("value", "right")], rows))

    publish(summary, out, write=write, json_file="summary.json", json_=json_, render=render)


def _in_loop(sc: Scenario, controller: str, out: Path | None, json_: bool) -> None:
    """``pdav simulate --controller c|c32``: the C export in the sampled loop, beside pdav's law."""
    from pdav.analysis.sampled.controller_in_loop import controller_in_loop

    console = Console(stderr=True)
    with console.status(f"compiling the C export and flying it ({controller}) beside pdav's law"):
        res = controller_in_loop(sc, controller)

    def render(con) -> None:
        c, m = res.exported, res.model
        label = "C (double)" if controller == "c" else "C (float)"
        rows = [
            ("max pointing error Psi% (%)",
             f"{m.max_pointing_error_percent:.7g}", f"{c.max_pointing_error_percent:.7g}"),
            ("final pointing error Psi% (%)",
             f"{m.final_pointing_error_percent:.7g}", f"{c.final_pointing_error_percent:.7g}"),
            ("max spin error |e_omega3| (rad/s)", f"{m.max_spin_error:.7g}", f"{c.max_spin_error:.7g}"),
            ("max torque on the body |tau| (N m)", f"{m.max_torque:.7g}", f"{c.max_torque:.7g}"),
            ("diverged", "YES" if m.diverged else "no", "YES" if c.diverged else "no"),
        ]  # fmt: skip
        con.print(table(f"pdav simulate --controller {controller} ({c.sample_rate_hz:g} Hz sampled loop)",
                        ["metric", ("pdav (double)", "right"), (label, "right")], rows))  # fmt: skip
        diffs = [
            ("max |R_c - R_pdav| (entry)", f"{res.max_rotation_difference:.3g}"),
            ("max |omega_c - omega_pdav| (rad/s)", f"{res.max_omega_difference:.3g}"),
            ("max |u_c - u_pdav| (N m)", f"{res.max_command_difference:.3g}"),
        ]
        if res.single_precision_suffices is not None:
            diffs.append(("single precision suffices", "yes" if res.single_precision_suffices else "NO"))
        con.print(table(None, ["difference", ("value", "right")], diffs))

    publish(res, out, json_file="summary.json", json_=json_, render=render)
