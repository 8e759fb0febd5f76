"""``pdav simulate``: the paper's tracking manoeuvre (Fig. 2) or any scenario."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

import typer
from rich.console import Console
from rich.table import Table

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, emit, get_scenario, progress_bar
from pdav.errors import ParameterError
from pdav.io.output import atomic_write_text, dumps_json, staged_output, write_netcdf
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
    from pdav.io.dataset import simulation_dataset

    sc = apply_overrides(get_scenario(scenario), reference, segment_duration, step)
    console = Console(stderr=True)
    with progress_bar(console, "s") as bar:
        task = bar.add_task("integrating", total=sc.reference.duration)
        res = simulate(sc, progress=lambda done, total: bar.update(task, completed=done))
    spec = spectra(res)
    summary = tracking_summary(res, spec)
    if out is not None:
        from pdav.plots.tracking import fig2_panels

        with staged_output(out) as stage:
            write_netcdf(simulation_dataset(res), stage / "simulation.nc")
            atomic_write_text(stage / "summary.json", dumps_json(summary) + "\n")
            fig2_panels(res, spec, stage)
        console.print(f"wrote {out}/simulation.nc, summary.json, fig2a-d PNGs")
    if json_:
        emit(dumps_json(summary))
        return
    table = Table(title="pdav simulate")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key in ("max_pointing_error_percent", "max_spin_error", "max_torque", "orthogonality_error",
                "steps", "step", "duration", "wall_time"):  # fmt: skip
        v = summary[key]
        table.add_row(key, f"{v:.6g}" if isinstance(v, float) else str(v))
    comps = ", ".join(f"{c:.4g}" for c in summary["max_torque_components"])
    table.add_row("max_torque_components", comps)
    for name, s in summary["spectra"].items():
        if s is not None:
            peaks = ", ".join(f"{p:.2f}" for p in s["peaks_hz"][:3])
            table.add_row(f"peaks {name} (Hz)", f"{peaks}  (df {s['resolution_hz']:.3f})")
    Console().print(table)
