"""``pdav basin``: a convergence map over the sphere of initial pointing directions."""

from __future__ import annotations

import math
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, emit, get_scenario, progress_bar
from pdav.errors import ParameterError

__all__ = ["basin_command", "parse_spins", "SchedulerOption", "WorkersOption"]

SchedulerOption = typer.Option(
    "local",
    "--scheduler",
    help="'local' (start a LocalCluster, the default), 'none' (this process, no Dask) "
    "or the address of a running Dask scheduler (tcp://host:8786).",
)

WorkersOption = typer.Option(
    None, "--workers", min=1, help="Local cluster workers, at least 1 (default: cores)."
)


def parse_spins(text: str | None) -> list[float] | None:
    """``"1000,-1000,0"`` -> ``[1000.0, -1000.0, 0.0]`` (rad/s); ``None`` stays ``None``.

    Every spin must be finite (``nan`` and ``inf`` parse as floats but are refused)."""
    if text is None:
        return None
    try:
        spins = [float(s) for s in text.replace(" ", "").split(",") if s]
    except ValueError:
        raise ParameterError("--spins", text, "must be numbers separated by commas (rad/s)") from None
    if not spins:
        raise ParameterError("--spins", text, "must list at least one spin (rad/s)")
    if not all(math.isfinite(s) for s in spins):
        raise ParameterError("--spins", text, "every spin must be a finite number (rad/s)")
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
    scheduler: str = SchedulerOption,
    workers: int | None = WorkersOption,
    out: Path | None = typer.Option(None, "--out", help="Write basin.nc, CSV, JSON, PNG, HTML here."),
    json_: bool = JsonOption,
) -> None:
    """Map convergence to the desired equilibrium over all initial pointing directions."""
    check_out(out)
    from pdav.analysis.basin import convergence_map, plot_map_html, plot_map_png, psi0_statistics
    from pdav.integrate.batch import FlowSettings
    from pdav.integrate.cluster import open_client
    from pdav.io.output import atomic_write_text, dumps_json, staged_output, write_netcdf

    sc = get_scenario(scenario)
    if points < 1:
        raise ParameterError("--points", points, "must be a positive integer")
    spin_list = parse_spins(spins)
    total = points * (1 if spin_list is None else len(spin_list))
    settings = FlowSettings(
        horizon=horizon,
        step=sc.integrator.step if step is None else step,
        tol=tol,
        saddle_radius=saddle_radius,
        chunk_size=min(chunk, total),
    )
    console = Console(stderr=True)
    t0 = time.perf_counter()
    with open_client(scheduler, n_workers=workers) as client, progress_bar(console) as bar:
        task = bar.add_task("integrating", total=total)
        ds = convergence_map(
            sc,
            points,
            spin_list,
            settings,
            keep_reference=keep_reference,
            client=client,
            progress=lambda done, total: bar.update(task, completed=done),
        )
    wall = time.perf_counter() - t0
    stats = psi0_statistics(ds)
    n = int(ds["converged"].size)
    summary = {
        "points": points,
        "spins": ds["spin"].values.tolist(),
        "trajectories": n,
        "fraction_converged": float(ds["converged"].values.mean()),
        "fraction_near_saddle": float(ds["near_saddle"].values.mean()),
        "steps": int(ds.attrs["steps"]),
        "steps_per_second": ds.attrs["steps"] / wall,
        "wall_time": wall,
        "horizon": ds.attrs["horizon_s"],
        "step": settings.step,
        "tol": tol,
        "saddle_radius": saddle_radius,
        "scheduler": scheduler,
        "max_orthogonality_error": float(ds["orthogonality"].values.max()),
        "psi0_statistics": stats,
    }
    if out is not None:
        with staged_output(out) as stage:
            write_netcdf(ds, stage / "basin.nc")
            cols = list(stats[0])
            lines = [",".join(cols)] + [",".join(f"{r[c]:.6g}" for c in cols) for r in stats]
            atomic_write_text(stage / "psi0_statistics.csv", "\n".join(lines) + "\n")
            atomic_write_text(stage / "summary.json", dumps_json(summary) + "\n")
            plot_map_png(ds, stage / "basin.png", stats)
            plot_map_html(ds, stage / "basin.html")
        console.print(f"wrote {out}/basin.nc, psi0_statistics.csv, summary.json, basin.png, basin.html")
    if json_:
        emit(dumps_json(summary))
        return
    table = Table(title=f"pdav basin: {n} trajectories, {summary['steps_per_second']:.3g} steps/s")
    for c in ("Psi(0) bin", "n", "converged", "near saddle", "Psi grew", "t_settle median (s)", "p90 (s)"):
        table.add_column(c, justify="right")
    for r in stats:
        table.add_row(
            f"[{r['psi0_lo']:g}, {r['psi0_hi']:g})",
            str(r["trajectories"]),
            f"{r['fraction_converged']:.3f}",
            f"{r['fraction_near_saddle']:.3f}",
            f"{r['fraction_overshoot']:.3f}",
            f"{r['t_settle_median']:.4g}",
            f"{r['t_settle_p90']:.4g}",
        )
    Console().print(table)
