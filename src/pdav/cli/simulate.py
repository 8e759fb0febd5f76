"""``pdav simulate``: the paper's tracking manoeuvre (Fig. 2) or any scenario."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table
from pdav.errors import ParameterError
from pdav.io.output import write_netcdf
from pdav.model.params import Integrator, Scenario

__all__ = ["simulate_command", "apply_overrides"]


def apply_overrides(
    sc: Scenario,
    reference: str | None = None,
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
    json_: bool = JsonOption,
) -> None:
    """Simulate the closed-loop PDAV tracking manoeuvre and report the paper's metrics."""
    check_out(out)
    from pdav.analysis.metrics import spectra, tracking_summary
    from pdav.integrate.simulate import simulate

    sc = apply_overrides(get_scenario(scenario), reference, segment_duration, step)
    if sc.implementation is not None:  # the scenario's hardware: the sampled loop
        return _sampled(sc, out, json_)
    console = Console(stderr=True)
    with progress_bar(console, "s") as bar:
        task = bar.add_task("integrating", total=sc.reference.duration)
        res = simulate(sc, progress=lambda done, total: bar.update(task, completed=done))
    spec = spectra(res)
    summary = tracking_summary(res, spec)

    def write(stage: Path) -> list[str]:
        from pdav.io.dataset import simulation_dataset
        from pdav.plots.tracking import fig2_panels

        write_netcdf(simulation_dataset(res), stage / "simulation.nc")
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
    from pdav.analysis.sampled_summary import sampled_summary
    from pdav.integrate.sampled_loop import simulate_sampled

    res = simulate_sampled(sc)
    summary = sampled_summary(res)

    def write(stage: Path) -> list[str]:
        from pdav.plots.sampled_run import write_sampled_run_figure

        write_netcdf(res.to_xarray(), stage / "sampled.nc")
        return ["sampled.nc", write_sampled_run_figure(res, stage).name]

    def render(con) -> None:
        s = summary
        rows = [
            ("loop", f"sampled at {s.sample_rate_hz:g} Hz, delay {s.delay_s:g} s"),
            ("max pointing error Psi% (%)", f"{s.max_pointing_error_percent:.6g}"),
            ("final pointing error Psi% (%)", f"{s.final_pointing_error_percent:.6g}"),
            ("max spin error |e_omega3| (rad/s)", f"{s.max_spin_error:.6g}"),
            ("max torque on the body |tau| (N m)", f"{s.max_torque:.6g}"),
            ("max |tau1|, |tau2|, |tau3| (N m)", ", ".join(f"{c:.4g}" for c in s.max_torque_components)),
            ("max |u1|, |u2|, |u3| commanded (N m)", ", ".join(f"{c:.4g}" for c in s.max_command_components)),
            ("diverged", "YES" if s.diverged else "no"),
            ("SO(3) drift max |R^T R - I|", f"{s.orthogonality_error:.3g}"),
            ("samples x RKMK4 steps each", f"{s.samples} x {s.steps_per_sample}"),
            ("duration (s)", f"{s.duration:g}"),
            ("wall time (s)", f"{s.wall_time:.3g}"),
        ]
        con.print(table("pdav simulate (sampled loop)", ["metric", ("value", "right")], rows))

    publish(summary, out, write=write, json_file="summary.json", json_=json_, render=render)
