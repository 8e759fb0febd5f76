"""``pdav montecarlo``: a dispersion campaign (see :mod:`pdav.analysis.robustness.montecarlo`)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, app, check_out, progress_bar, warn_hardware
from pdav.cli._output import publish, table
from pdav.cli.basin import WorkersOption
from pdav.model.params import MAX_SEED

__all__ = ["montecarlo_command"]


@app.command("montecarlo")
def montecarlo_command(
    scenario: Path | None = typer.Option(
        None,
        "--scenario",
        help="Campaign TOML with dispersions and specification tables, or a plain scenario "
        "(drawn with pdav's default spreads relative to it; default: the campaign shipped with "
        "pdav, on the paper scenario).",
    ),
    samples: int | None = typer.Option(
        None, "--samples", min=1, help="Samples to draw (default: the file's)."
    ),
    seed: int | None = typer.Option(
        None, "--seed", min=0, max=MAX_SEED, help="Campaign seed (default: the file's; below 2**63)."
    ),
    scheduler: str = typer.Option(
        "none",
        "--scheduler",
        help="'none' (this process, the default), 'local' (a private LocalCluster) or the "
        "address of a running Dask scheduler (tcp://host:8786).",
    ),
    workers: int | None = WorkersOption,
    out: Path | None = typer.Option(
        None,
        "--out",
        help="Folder for chunks/, montecarlo.json/.nc, worst/*.toml, PNGs (default: montecarlo-out; "
        "with --json and no --out nothing is written).",
    ),
    json_: bool = JsonOption,
) -> None:
    """Draw uncertain vehicles, fly each, and estimate the probability of meeting the spec."""
    if out is None and not json_:
        out = Path("montecarlo-out")  # the files a reader of the table will look for
    check_out(out)
    from pdav.analysis.robustness.montecarlo import load_campaign, run_montecarlo, write_montecarlo
    from pdav.integrate.cluster import open_client

    camp = load_campaign(scenario)
    warn_hardware(camp.base)
    kw = {k: v for k, v in (("samples", samples), ("seed", seed)) if v is not None}
    camp = camp.with_settings(**kw) if kw else camp
    console = Console(stderr=True)
    with open_client(scheduler, n_workers=workers) as client, progress_bar(console) as bar:
        task = bar.add_task("monte carlo (samples)", total=camp.settings.samples)
        res = run_montecarlo(
            camp,
            out,
            client=client,
            progress=lambda d, n: bar.update(task, completed=d, total=n),
            workers=workers if client is None else None,
        )

    def render(con) -> None:
        d = res.to_dict()
        rows = res.summary_rows()
        con.print(table("pdav montecarlo", ["quantity", ("value", "right")], rows))
        sens = [
            (r["parameter"], f"{r['rho']:+.3f}", f"{r['p_value']:.2g}")
            for r in d["sensitivity"]["ranking"][:8]
        ]
        if sens:
            con.print(
                table(
                    "sensitivity (Spearman rho with utilisation)",
                    ["parameter", ("rho", "right"), ("p", "right")],
                    sens,
                )
            )
        worst = [
            (w["sample"], f"{w['utilisation']:.4g}", "yes" if w["passed"] else "NO", w["file"])
            for w in d["worst"]
        ]
        if worst:
            con.print(
                table(
                    "worst samples", [("sample", "right"), ("utilisation", "right"), "passed", "file"], worst
                )
            )

    def write(stage: Path) -> list[str]:
        from pdav.plots.montecarlo import write_montecarlo_figures

        return write_montecarlo(res, stage) + write_montecarlo_figures(res, stage)

    publish(
        res,
        out,
        write=write,
        json_file="montecarlo.json",
        files="names",
        json_=json_,
        render=render,
        keep=("chunks",),
    )
