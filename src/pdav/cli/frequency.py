"""``pdav frequency`` (eq:freqest against the measured lines) and ``pdav actuator-chart``."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table
from pdav.errors import ParameterError
from pdav.io.output import atomic_write_text, write_netcdf

__all__ = ["frequency_command", "actuator_chart_command"]


def _positive(name: str, value: float | None) -> float | None:
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise ParameterError(name, value, "must be a positive number of rad/s")
    return value


def _render_frequency(rep, con) -> None:
    from pdav.analysis.linear.frequency import EULER_CONVENTION, PAPER_ESTIMATE_HZ

    est = rep.estimate
    con.print(
        f"eq:freqest: nutation {est.nutation_hz:.4f} Hz, precession {est.precession_hz:.4f} Hz "
        f"at omega_d = {est.omega_d:g} rad/s (mu_1 = {est.mu_1:.4f} rad/s"
        + (f"; the paper prints {PAPER_ESTIMATE_HZ} Hz)" if rep.paper_spin else ")"),
    )
    con.print(f"Euler convention: {EULER_CONVENTION}")
    rows = []
    for name, s in rep.spectra.items():
        peaks = ", ".join(f"{p.hz:.2f} ({p.amplitude:.2g})" for p in s.peaks[:3]) or "none resolved"
        near = rep.line_by_signal.get(name, {})
        at = (
            "none"
            if near.get("nearest_hz") is None
            else f"{near['nearest_hz']:.3f} ({near['amplitude']:.2g})"
        )
        rows.append((name, f"{s.resolution_hz:.3f}", peaks, at + (" LINE" if near.get("present") else "")))
    con.print(
        table(
            "measured lines (Hann window, interpolated), strongest first",
            ["signal", "bin (Hz)", "lines: Hz (amplitude)", f"near {rep.line_hz:.4g} Hz"],
            rows,
        )
    )
    con.print(
        f"searched for {rep.line_hz:.4f} Hz: {rep.line_source}; LINE = a line within one bin of it; "
        "amplitudes in the signal's units (rad/s, N m)",
    )
    t = rep.torque
    comps = ", ".join(f"{c:.4g}" for c in t.peak_components_simulated)
    pcomps = ", ".join(f"{c:.4g}" for c in t.peak_components_predicted)
    con.print(
        f"peak torque {t.peak_torque_simulated:.4g} N m ({comps}); "
        f"predicted {t.peak_torque_predicted:.4g} N m ({pcomps})",
    )


@app.command("frequency")
def frequency_command(
    scenario: Path | None = ScenarioOption,
    omega_d: float | None = typer.Option(
        None, "--omega-d", help="Spin omega_d (rad/s); also the initial body rate omega_d e3."
    ),
    json_: bool = JsonOption,
) -> None:
    """Nutation/precession estimate (eq:freqest) against the measured spectral lines."""
    from pdav.analysis.linear.frequency_report import frequency_report
    from pdav.analysis.tracking.actuator import with_spin_and_duration

    sc = with_spin_and_duration(get_scenario(scenario), spin=_positive("--omega-d", omega_d))
    console = Console(stderr=True)
    with progress_bar(console, "s") as bar:
        task = bar.add_task("integrating", total=sc.reference.duration)
        rep = frequency_report(sc, progress=lambda done, total: bar.update(task, completed=done))
    publish(rep, json_=json_, render=lambda con: _render_frequency(rep, con))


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

    from pdav.analysis.summaries import actuator_demand_report
    from pdav.analysis.tracking.actuator import DEFAULT_DURATIONS, DEFAULT_SPINS, demand_table

    d = _floats("--durations", durations, DEFAULT_DURATIONS)
    w = _floats("--spins", spins, DEFAULT_SPINS)
    sc = get_scenario(scenario)
    console = Console(stderr=True)
    with progress_bar(console) as bar:
        task = bar.add_task("simulating grid", total=len(d) * len(w))
        rep = actuator_demand_report(sc, d, w, progress=lambda done, total: bar.update(task, completed=done))
    ds = rep.dataset

    def write(stage: Path) -> list[str]:
        from pdav.plots.actuator import demand_chart

        demand_chart(ds, stage / "actuator_demand.png")
        atomic_write_text(stage / "actuator_demand.csv", demand_table(ds))
        write_netcdf(ds, stage / "actuator_demand.nc")
        return ["actuator_demand.png", "actuator_demand.csv", "actuator_demand.nc"]

    def render(con) -> None:
        rows = []
        for i, dur in enumerate(rep.durations):
            for j, spin in enumerate(rep.spins):
                sim = ds.peak_torque_components.values[i, j]
                pred = ds.predicted_peak_torque_components.values[i, j]
                rows.append(
                    (
                        f"{dur:g}",
                        f"{spin:g}",
                        f"{float(ds.peak_torque[i, j]):.3g}",
                        f"{float(ds.predicted_peak_torque[i, j]):.3g}",
                        " ".join(f"{v:.2g}" for v in sim),
                        " ".join(f"{v:.2g}" for v in pred),
                        " ".join(f"{v:.0f}" for v in ds.line_hz.values[i, j]),
                    )
                )
        con.print(
            table(
                "pdav actuator-chart: peak torque (N m) and strongest lines (Hz)",
                [
                    "T (s)",
                    "spin (rad/s)",
                    "|u| sim",
                    "|u| pred",
                    "u1 u2 u3 sim",
                    "u1 u2 u3 pred",
                    "lines (Hz)",
                ],
                rows,
            )
        )
        con.print(
            "T: segment duration; sim: simulated max over every step; pred: analytic peak of exact "
            "tracking; lines: strongest Hann-interpolated line of u1, u2, u3",
        )

    publish(rep, out, write=write, files="paths", json_=json_, render=render)
