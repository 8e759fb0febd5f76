"""``pdav frequency`` (eq:freqest against the measured lines) and ``pdav actuator-chart``."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, emit, get_scenario, progress_bar
from pdav.errors import ParameterError
from pdav.io.output import atomic_write_text, dumps_json, staged_output, write_netcdf
from pdav.model.params import Scenario

__all__ = ["frequency_command", "actuator_chart_command", "frequency_report"]

#: the signals the issue asks for, in its order; the extra ones follow them in the JSON
MAIN_SIGNALS = ("theta_dot", "phi_dot", "omega1", "omega2", "u1", "u2", "u3")


def _positive(name: str, value: float | None) -> float | None:
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise ParameterError(name, value, "must be a positive number of rad/s")
    return value


def frequency_report(sc: Scenario, progress=None, res=None) -> dict:
    """Everything ``pdav frequency --json`` prints, for a resolved scenario.

    ``res``: the scenario's :class:`~pdav.integrate.simulate.SimulationResult` if the caller already
    has it (the report does), so the manoeuvre is not integrated twice.
    """
    from pdav.analysis.frequency import (
        EULER_CONVENTION,
        PAPER_ESTIMATE_HZ,
        PAPER_FFT_HZ,
        derivation_errors,
        measure,
        nutation_estimate,
        paper_line_report,
    )
    from pdav.analysis.torque_lines import compare_with_simulation
    from pdav.integrate.simulate import simulate

    est = nutation_estimate(sc)
    if res is None:
        res = simulate(sc, progress=progress)
    spec = measure(res)
    names = [n for n in MAIN_SIGNALS if n in spec] + [n for n in spec if n not in MAIN_SIGNALS]
    cmp = compare_with_simulation(res)
    return {
        "estimate_hz": {"nutation": est.nutation_hz, "precession": est.precession_hz},
        "estimate": {
            "formula": "eq:freqest f = (omega_d + mu_1)/(2 pi), frozen eq:mat at eq:des",
            "omega_d": est.omega_d,
            "lambda_1": est.lambda_1,
            "lambda_2": est.lambda_2,
            "mu_1": est.mu_1,
            "difference_tone_hz": est.difference_hz,
            "paper_estimate_hz": PAPER_ESTIMATE_HZ,
        },
        "derivation_vs_expm": derivation_errors(est),
        "euler_convention": EULER_CONVENTION,
        "measured": {n: spec[n].to_dict() for n in names},
        "paper_fft_line": {"hz": PAPER_FFT_HZ, "by_signal": paper_line_report(spec)},
        "comparison": {
            n: None
            if not spec[n].peaks
            else {
                "strongest_hz": spec[n].peaks[0].hz,
                "minus_estimate_hz": spec[n].peaks[0].hz - est.nutation_hz,
                "minus_paper_fft_hz": spec[n].peaks[0].hz - PAPER_FFT_HZ,
                "resolution_hz": spec[n].resolution_hz,
            }
            for n in names
        },
        "actuator": {
            "peak_torque": cmp["peak_torque"]["simulated"],
            "peak_torque_components": cmp["peak_torque_components"]["simulated"],
            "predicted_peak_torque": cmp["peak_torque"]["predicted"],
            "predicted_peak_torque_components": cmp["peak_torque_components"]["predicted"],
            "exact_tracking_peak_torque": cmp["exact_tracking"]["peak_torque"],
            "exact_tracking_peak_torque_components": cmp["exact_tracking"]["peak_torque_components"],
        },
        "torque_lines": cmp["lines"],
        "tracking": cmp["tracking"],
        "controller_model": "the plant" if sc.controller_model is None else "mismatched (see scenario)",
        "duration": res.duration,
        "sample_rate": sc.integrator.sample_rate,
    }


@app.command("frequency")
def frequency_command(
    scenario: Path | None = ScenarioOption,
    omega_d: float | None = typer.Option(
        None, "--omega-d", help="Spin omega_d (rad/s); also the initial body rate omega_d e3."
    ),
    json_: bool = JsonOption,
) -> None:
    """Nutation/precession estimate (eq:freqest) against the measured spectral lines."""
    from pdav.analysis.actuator import with_spin_and_duration

    sc = with_spin_and_duration(get_scenario(scenario), spin=_positive("--omega-d", omega_d))
    console = Console(stderr=True)
    with progress_bar(console, "s") as bar:
        task = bar.add_task("integrating", total=sc.reference.duration)
        rep = frequency_report(sc, progress=lambda done, total: bar.update(task, completed=done))
    if json_:
        emit(dumps_json(rep))
        return
    est = rep["estimate_hz"]
    out = Console()
    out.print(
        f"eq:freqest: nutation {est['nutation']:.4f} Hz, precession {est['precession']:.4f} Hz "
        f"(mu_1 = {rep['estimate']['mu_1']:.4f} rad/s; paper {rep['estimate']['paper_estimate_hz']} Hz)"
    )
    out.print(f"Euler convention: {rep['euler_convention']}")
    table = Table(title="measured lines (Hann window, interpolated), strongest first")
    for col in (
        "signal",
        "resolution (Hz)",
        "lines: Hz (amplitude)",
        f"near {rep['paper_fft_line']['hz']} Hz",
    ):
        table.add_column(col)
    for name, m in rep["measured"].items():
        peaks = ", ".join(f"{p['hz']:.3f} ({p['amplitude']:.3g})" for p in m["peaks"][:3])
        near = rep["paper_fft_line"]["by_signal"][name]
        at = "none" if near["nearest_hz"] is None else f"{near['nearest_hz']:.3f} ({near['amplitude']:.2g})"
        table.add_row(name, f"{m['resolution_hz']:.4f}", peaks, at + (" LINE" if near["present"] else ""))
    out.print(table)
    act = rep["actuator"]
    comps = ", ".join(f"{c:.4g}" for c in act["peak_torque_components"])
    pcomps = ", ".join(f"{c:.4g}" for c in act["predicted_peak_torque_components"])
    pk, pp = act["peak_torque"], act["predicted_peak_torque"]
    out.print(f"peak torque {pk:.4g} N m ({comps}); predicted {pp:.4g} N m ({pcomps})")


def _floats(name: str, text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ParameterError(name, text, "must be comma-separated numbers, e.g. 0.5,1,2") from None
    if not vals or not all(math.isfinite(v) and v > 0.0 for v in vals):
        raise ParameterError(name, text, "must be comma-separated positive numbers")
    return vals


@app.command("actuator-chart")
def actuator_chart_command(
    scenario: Path | None = ScenarioOption,
    out: Path = typer.Option(Path("actuator"), "--out", help="Folder for the chart and its data."),
    durations: str | None = typer.Option(None, "--durations", help="Segment durations (s), e.g. 0.5,1,2,4."),
    spins: str | None = typer.Option(None, "--spins", help="Spins (rad/s), e.g. 600,1000,1400."),
    json_: bool = JsonOption,
) -> None:
    """Peak torque per axis and its frequency content over segment durations and spins."""
    check_out(out)

    from pdav.analysis.actuator import (
        DEFAULT_DURATIONS,
        DEFAULT_SPINS,
        actuator_demand,
        demand_chart,
        demand_table,
    )

    d = _floats("--durations", durations, DEFAULT_DURATIONS)
    w = _floats("--spins", spins, DEFAULT_SPINS)
    sc = get_scenario(scenario)
    console = Console(stderr=True)
    with progress_bar(console) as bar:
        task = bar.add_task("simulating grid", total=len(d) * len(w))
        ds = actuator_demand(sc, d, w, progress=lambda done, total: bar.update(task, completed=done))
    with staged_output(out) as stage:
        demand_chart(ds, stage / "actuator_demand.png")
        atomic_write_text(stage / "actuator_demand.csv", demand_table(ds))
        write_netcdf(ds, stage / "actuator_demand.nc")
    files = [str(out / n) for n in ("actuator_demand.png", "actuator_demand.csv", "actuator_demand.nc")]
    summary = {
        "files": files,
        "segment_duration": d,
        "spin": w,
        "peak_torque": ds.peak_torque.values,
        "predicted_peak_torque": ds.predicted_peak_torque.values,
    }
    if json_:
        emit(dumps_json(summary))
    else:
        Console().print("wrote " + ", ".join(files))
