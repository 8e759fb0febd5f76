"""``pdav basin``: a convergence map over the sphere of initial pointing directions."""

from __future__ import annotations

import math
import time
from pathlib import Path

import typer
from rich.console import Console, JustifyMethod

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table
from pdav.errors import ParameterError
from pdav.model.params import MAX_SPIN

__all__ = ["basin_command", "parse_spins", "SchedulerOption", "BasinSchedulerOption", "WorkersOption"]

SchedulerOption = typer.Option(
    "local",
    "--scheduler",
    help="'local' (start a LocalCluster, the default), 'none' (this process, no Dask) "
    "or the address of a running Dask scheduler (tcp://host:8786).",
)

BasinSchedulerOption = typer.Option(
    "none",
    "--scheduler",
    help="'none' (this process, one thread per core: the default; no process start-up), "
    "'local' (start a LocalCluster of worker processes) or the address of a running Dask "
    "scheduler (tcp://host:8786). Same map on each.",
)

WorkersOption = typer.Option(
    None, "--workers", min=1, help="Local cluster workers, at least 1 (default: cores)."
)


def parse_spins(text: str | None, option: str = "--spins", unit: str = "rad/s") -> list[float] | None:
    """``"1000,-1000,0"`` -> ``[1000.0, -1000.0, 0.0]`` (rad/s); ``None`` stays ``None``.

    Every spin must be finite (``nan`` and ``inf`` parse as floats but are refused)."""
    if text is None:
        return None
    try:
        spins = [float(s) for s in text.replace(" ", "").split(",") if s]
    except ValueError:
        raise ParameterError(option, text, f"must be numbers separated by commas ({unit})") from None
    if not spins:
        raise ParameterError(option, text, f"must list at least one value ({unit})")
    if not all(math.isfinite(s) for s in spins):
        raise ParameterError(option, text, f"every value must be a finite number ({unit})")
    return spins


@app.command("basin")
def basin_command(
    scenario: Path | None = ScenarioOption,
    points: int = typer.Option(2000, "--points", help="Initial directions (Fibonacci lattice on S^2)."),
    spins: str | None = typer.Option(
        None, "--spins", help="Initial spins omega(0).e3, comma separated (rad/s); default: spin_d."
    ),
    horizon: float = typer.Option(0.1, "--horizon", help="Integration time (s)."),
    step: float | None = typer.Option(None, "--step", help="Fixed step (s); default: the scenario's."),
    tol: float = typer.Option(1e-3, "--tol", help="eq:dmet distance counted as converged."),
    saddle_radius: float = typer.Option(
        1e-2, "--saddle-radius", help="eq:dmet distance to the antipodal saddle that counts as 'near'."
    ),
    chunk: int = typer.Option(512, "--chunk", help="Trajectories integrated together (bounds memory)."),
    keep_reference: bool = typer.Option(
        False, "--keep-reference", help="Use the scenario's reference instead of holding R_d = I."
    ),
    scheduler: str = BasinSchedulerOption,
    workers: int | None = WorkersOption,
    torque_limits: str | None = typer.Option(
        None,
        "--torque-limits",
        help="Run the sampled loop under these torque limits instead, comma separated (N m, every "
        "axis), or 'auto' (8 from above the largest demand down to a thousandth of it): the "
        "fraction converged against the limit.",
    ),
    sample_rate: float | None = typer.Option(
        None,
        "--sample-rate",
        help="With --torque-limits: controller rate (Hz); default the scenario's, else 4x the critical rate.",
    ),
    out: Path | None = typer.Option(None, "--out", help="Write basin.nc, CSV, JSON, PNG, HTML here."),
    json_: bool = JsonOption,
) -> None:
    """Map convergence to the desired equilibrium over all initial pointing directions."""
    check_out(out)
    sc = get_scenario(scenario)
    if points < 1:
        raise ParameterError("--points", points, "must be a positive integer")
    if torque_limits is not None:
        _torque_basin(sc, torque_limits, sample_rate, points, horizon, tol, out, json_)
        return
    from pdav.analysis.summaries import basin_report
    from pdav.integrate.batch import FlowSettings
    from pdav.integrate.cluster import open_client

    spin_list = parse_spins(spins)
    if spin_list is not None and max(abs(w) for w in spin_list) > MAX_SPIN:
        raise ParameterError(
            "--spins", spins, f"every spin must be at most {MAX_SPIN:g} rad/s, as a scenario's"
        )
    total = points * (1 if spin_list is None else len(spin_list))
    settings = FlowSettings(
        horizon=horizon,
        step=sc.integrator.step if step is None else step,
        tol=tol,
        saddle_radius=saddle_radius,
        chunk_size=min(chunk, total),
    )
    console = Console(stderr=True)
    started = time.perf_counter()
    with open_client(scheduler, n_workers=workers) as client, progress_bar(console) as bar:
        startup = time.perf_counter() - started  # a cluster's start counts in the wall time too
        task = bar.add_task("integrating", total=total)
        rep = basin_report(
            sc,
            points,
            spin_list,
            settings,
            keep_reference=keep_reference,
            client=client,
            scheduler=scheduler,
            startup_s=startup,
            progress=lambda done, total: bar.update(task, completed=done),
        )

    def write(stage: Path) -> list[str]:
        from pdav.io.output import atomic_write_text, write_netcdf
        from pdav.plots.basin import plot_map_html, plot_map_png

        write_netcdf(rep.dataset, stage / "basin.nc")
        atomic_write_text(stage / "psi0_statistics.csv", rep.statistics_csv())
        plot_map_png(rep.dataset, stage / "basin.png", [dict(r) for r in rep.psi0_statistics])
        plot_map_html(rep.dataset, stage / "basin.html")
        return ["basin.nc", "psi0_statistics.csv", "basin.png", "basin.html"]

    def render(con) -> None:
        d = rep.to_dict()
        rows = [
            (
                f"[{r['psi0_lo']:g}, {r['psi0_hi']:g})",
                str(r["trajectories"]),
                f"{r['fraction_converged']:.3f}",
                f"{r['fraction_near_saddle']:.3f}",
                f"{r['fraction_overshoot']:.3f}",
                f"{r['t_settle_median']:.4g}",
                f"{r['t_settle_p90']:.4g}",
            )
            for r in rep.psi0_statistics
        ]
        cols = ["Psi(0) bin", "n", "converged", "near saddle", "Psi grew", "t_settle median (s)", "p90 (s)"]
        title = f"pdav basin: {d['trajectories']} trajectories, {d['steps_per_second']:.3g} steps/s"
        con.print(table(title, [(c, "right") for c in cols], rows))
        con.print(
            "Psi(0): initial pointing error eq:psi (0 = on target, 2 = opposite); fractions of the "
            f"bin's trajectories; converged: eq:dmet distance to the desired equilibrium below {tol:g}; near "
            f"saddle: within {saddle_radius:g} of the antipodal saddle at some time; Psi grew: Psi "
            "rose above Psi(0); t_settle: time to converge, over the converged trajectories",
        )

    publish(rep, out, write=write, json_file="summary.json", json_=json_, render=render)


def _torque_basin(sc, text: str, sample_rate, points: int, horizon: float, tol: float, out, json_) -> None:
    """``pdav basin --torque-limits``: :func:`pdav.analysis.flows.torque_basin.torque_basin`."""
    from pdav.analysis.flows.torque_basin import torque_basin

    limits = None if text.strip() == "auto" else parse_spins(text, "--torque-limits", "N m")
    console = Console(stderr=True)
    with progress_bar(console) as bar:
        task = bar.add_task("sampled loop", total=None)
        tb = torque_basin(
            sc, limits, points, horizon=horizon, tol=tol, sample_rate=sample_rate,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )  # fmt: skip

    def write(stage: Path) -> list[str]:
        from pdav.io.output import write_netcdf
        from pdav.plots.implementing import write_torque_basin_figure

        write_netcdf(tb.to_xarray(), stage / "torque_basin.nc")
        write_torque_basin_figure(tb, stage / "torque_basin.png")
        return ["torque_basin.nc", "torque_basin.png"]

    def render(con) -> None:
        rows = [
            (f"{x:.4g}", f"{f:.3f}", f"{lo:.3f}")
            for x, f, lo in zip(tb.limit_scale, tb.fraction_converged, tb.fraction_unsaturated, strict=True)
        ]
        title = (
            f"pdav basin --torque-limits: {tb.points.shape[0]} attitudes, {tb.sample_rate_hz:.6g} Hz "
            f"({tb.rate_source}), {tb.horizon_s:.4g} s"
        )
        cols: list[tuple[str, JustifyMethod]] = [
            ("limit (N m)", "right"),
            ("converged", "right"),
            ("never saturates", "right"),
        ]
        con.print(table(title, cols, rows))
        con.print(
            f"without a limit {tb.fraction_free:.3f} converge; largest demand "
            f"{float(tb.peak_demand.max()):.4g} N m; "
            f"converged: eq:dmet below {tb.tol:g} at the last sample; 'never saturates': converges and never "
            "asks for more than the limit (a lower bound)"
        )

    publish(tb, out, write=write, json_file="torque_basin.json", json_=json_, render=render)
