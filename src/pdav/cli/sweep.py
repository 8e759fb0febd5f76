"""``pdav sweep SPEC.toml``: a resumable parameter sweep (see :mod:`pdav.analysis.robustness.sweep`)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, app, check_out, progress_bar
from pdav.cli._output import publish, table
from pdav.cli.basin import SchedulerOption, WorkersOption
from pdav.errors import PdavError

__all__ = ["sweep_command"]


@app.command("sweep")
def sweep_command(
    spec_file: Path = typer.Argument(
        ..., help="Sweep specification (TOML, see pdav.analysis.robustness.sweep)."
    ),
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
    from pdav.analysis.robustness.sweep import load_sweep_spec
    from pdav.analysis.summaries import sweep_report
    from pdav.integrate.cluster import open_client
    from pdav.io.output import atomic_write_text, dumps_json

    spec = load_sweep_spec(spec_file)
    console = Console(stderr=True)
    with open_client(scheduler, n_workers=workers) as client, progress_bar(console) as bar:
        task = bar.add_task("sweeping (chunks)", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        rep = sweep_report(spec, out, client=client, scheduler=scheduler, progress=progress)
    d = rep.to_dict()
    atomic_write_text(Path(out) / "summary.json", dumps_json(d) + "\n")

    def render(con) -> None:
        title = (
            f"pdav sweep: {rep.spec.n_points} points, {rep.run.computed_chunks} chunks computed, "
            f"{rep.run.reused_chunks} reused"
        )
        rows = [(name, f"{r['min']:.4g}", f"{r['max']:.4g}") for name, r in d["results"].items()]
        con.print(table(title, ["result", ("min", "right"), ("max", "right")], rows))

    publish(rep, json_=json_, render=render)
    if not json_:
        from pdav.io.output import display_path

        console.print(
            f"wrote {display_path(rep.run.path)} and {display_path(out)}/summary.json", markup=False
        )
