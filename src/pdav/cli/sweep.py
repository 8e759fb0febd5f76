"""``pdav sweep SPEC.toml``: a resumable parameter sweep (see :mod:`pdav.analysis.sweep`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from pdav.cli._app import JsonOption, app, check_out, emit, progress_bar
from pdav.cli.basin import SchedulerOption, WorkersOption
from pdav.errors import PdavError

__all__ = ["sweep_command"]


@app.command("sweep")
def sweep_command(
    spec_file: Path = typer.Argument(..., help="Sweep specification (TOML, see pdav.analysis.sweep)."),
    scheduler: str = SchedulerOption,
    workers: int | None = WorkersOption,
    out: Path = typer.Option(Path("sweep-out"), "--out", help="Folder for chunks/ and sweep.nc (resumable)."),
    json_: bool = JsonOption,
) -> None:
    """Run the analysis of SPEC.toml at every grid point; rerun to resume an interrupted sweep."""
    check_out(out)
    chunks = Path(out) / "chunks"
    if chunks.exists() and not chunks.is_dir():
        raise PdavError(f"{chunks} is not a folder: the sweep keeps its chunks there; use another --out")
    from pdav.analysis.sweep import load_sweep_spec, run_sweep
    from pdav.integrate.cluster import open_client
    from pdav.io.output import atomic_write_text, dumps_json

    spec = load_sweep_spec(spec_file)
    console = Console(stderr=True)
    with open_client(scheduler, n_workers=workers) as client, progress_bar(console) as bar:
        task = bar.add_task("sweeping (chunks)", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        run = run_sweep(spec, out, client=client, progress=progress)
    ds = run.dataset
    summary = {
        "points": spec.n_points,
        "parameters": {name: list(vals) for name, vals in spec.parameters},
        "analysis": spec.analysis,
        "chunks": run.chunks,
        "computed_chunks": run.computed_chunks,
        "reused_chunks": run.reused_chunks,
        "steps": run.steps,
        "steps_per_second": run.steps / run.wall_time if run.wall_time > 0 else math.nan,
        "wall_time": run.wall_time,
        "path": str(run.path),
        "scheduler": scheduler,
    }
    if "fraction_converged" in ds:
        summary["fraction_converged"] = float(np.nanmean(ds["fraction_converged"].values))
    elif "converged" in ds:
        summary["fraction_converged"] = float(np.nanmean(ds["converged"].values))
    summary["results"] = {
        name: {"min": float(np.nanmin(ds[name].values)), "max": float(np.nanmax(ds[name].values))}
        for name in ds.data_vars
        if np.isfinite(ds[name].values).any()
    }
    atomic_write_text(Path(out) / "summary.json", dumps_json(summary) + "\n")
    if json_:
        emit(dumps_json(summary))
        return
    table = Table(title=f"pdav sweep: {spec.n_points} points, {run.computed_chunks} chunks computed, "
                  f"{run.reused_chunks} reused")  # fmt: skip
    table.add_column("result")
    table.add_column("min", justify="right")
    table.add_column("max", justify="right")
    for name, r in summary["results"].items():
        table.add_row(name, f"{r['min']:.4g}", f"{r['max']:.4g}")
    Console().print(table)
    console.print(f"wrote {run.path} and {out}/summary.json")
