"""``pdav sampling``: the sample rate, delay and actuator bandwidth the sampled loop needs."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table
from pdav.io.output import write_netcdf

__all__ = ["sampling_command"]


def _fmt(x, unit: str = "") -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    return f"{x:.6g}{unit}"


@app.command("sampling")
def sampling_command(
    scenario: Path | None = ScenarioOption,
    omega_d: str | None = typer.Option(
        None, "--omega-d", help="Sweep the spin START:STOP:N (rad/s) and draw the critical rate."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Write sampling.json (and .nc, .png for a sweep) here."
    ),
    json_: bool = JsonOption,
) -> None:
    """Linear stability of the sampled (zero-order-hold) loop at the desired equilibrium."""
    check_out(out)
    from pdav.analysis.sampled.sampling import sampling_analysis, sampling_sweep
    from pdav.cli.linearize import parse_range

    sc = get_scenario(scenario)  # also warns when the gyro range is below the spin
    spins = parse_range(omega_d) if omega_d is not None else None
    console = Console(stderr=True)
    if spins is None:
        with console.status("critical sample rate, delay and bandwidth; checks by simulation"):
            res = sampling_analysis(sc)

        def render(con) -> None:
            rows = [
                ("spin omega_d (rad/s)", _fmt(res.spin)),
                ("critical sample rate, exact map (Hz)", _fmt(res.critical_sample_rate_hz)),
                ("critical rate, python-control ZOH (Hz)", _fmt(res.critical_zoh_hz)),
                ("critical rate, ZOH of the frozen model (Hz)", _fmt(res.critical_frozen_zoh_hz)),
                ("confirmed: diverges at 0.8x", _fmt(res.confirmed_below)),
                ("confirmed: converges at 1.2x", _fmt(res.confirmed_above)),
                ("scenario sample rate (Hz)", _fmt(res.sample_rate_hz)),
                ("spectral radius there", _fmt(res.spectral_radius)),
                ("stable", _fmt(res.stable)),
                ("max delay (s)", _fmt(res.max_delay_s)),
                ("min actuator bandwidth (Hz)", _fmt(res.min_actuator_bandwidth_hz)),
                ("autodiff vs finite differences", _fmt(res.fd_rel_error)),
                ("exact vs ZOH Jacobian", _fmt(res.zoh_rel_error)),
                ("nutation estimate (Hz)", _fmt(res.nutation_hz)),
            ]
            con.print(table("pdav sampling", ["quantity", ("value", "right")], rows))

        publish(res, out, json_file="sampling.json", json_=json_, render=render)
        return

    with progress_bar(console) as bar:
        task = bar.add_task("spins", total=spins.size)
        sw = sampling_sweep(sc, spins.tolist(), progress=lambda k, n: bar.update(task, completed=k))

    def write(stage: Path) -> list[str]:
        from pdav.plots.sampling import write_sampling_figure

        write_netcdf(sw.to_xarray(), stage / "sampling.nc")
        write_sampling_figure(sw, stage / "sampling.png")
        return ["sampling.nc", "sampling.png"]

    def render_sweep(con) -> None:
        both = None if sw.confirmed_below is None else sw.confirmed_below & sw.confirmed_above
        rows = [
            (f"{w:g}", _fmt(a), _fmt(b), _fmt(c), _fmt(n), "-" if both is None else _fmt(bool(both[k])))
            for k, (w, a, b, c, n) in enumerate(
                zip(sw.spins, sw.critical_hz, sw.critical_zoh_hz, sw.critical_frozen_zoh_hz, sw.nutation_hz,
                    strict=True)
            )
        ]  # fmt: skip
        cols = ["omega_d", "critical Hz", "ZOH Hz", "frozen Hz", "nutation Hz", "confirmed"]
        con.print(table("pdav sampling: critical ZOH rate against the spin", cols, rows))

    publish(sw, out, write=write, json_file="sampling.json", json_=json_, render=render_sweep)
