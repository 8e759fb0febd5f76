"""``pdav reproduce``: the whole paper in one command, as a report read in a browser."""

from __future__ import annotations

import threading
from pathlib import Path

import typer
from rich.console import Console

from pdav.cli._app import ScenarioOption, app, check_out, get_scenario_and_source, progress_bar, warn_hardware
from pdav.io.scenario import scenario_source

__all__ = ["reproduce_command"]


@app.command("reproduce")
def reproduce_command(
    scenario: Path | None = ScenarioOption,
    out: Path = typer.Option(Path("pdav-report"), "--out", help="Report folder."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Recompute every study."),
) -> None:
    """Run every study of the paper and write OUT/report.html, summary.json, figures and data."""
    check_out(out)
    from pdav.analysis.robustness.campaign import is_campaign
    from pdav.report import reproduce
    from pdav.report.studies import studies_for, study_weights
    from pdav.report.workers import report_workers

    if is_campaign(scenario):  # a scenario with [dispersions]: its Monte Carlo section too
        from pdav.analysis.robustness.campaign import load_campaign
        from pdav.report.montecarlo_study import campaign_study

        camp = load_campaign(scenario)
        sc = camp.base
        warn_hardware(sc)
        studies = studies_for(sc)
        studies["montecarlo"] = campaign_study(camp, str(scenario))
        source = scenario_source(scenario)
    else:
        sc, source = get_scenario_and_source(scenario)
        studies = studies_for(sc)
    console = Console(stderr=True)
    # one bar for the whole reproduction, in percent of the expected work: each study
    # weighs what it costs (measured, pdav.report.studies.STUDY_COST), so the ETA holds
    w = study_weights(sc, studies)
    scale = 100.0 / max(sum(w.values()), 1e-9)
    # the share of each study done; studies may run two at a time (pdav.report.workers),
    # so the bar shows the sum of the shares, whatever their order
    share = dict.fromkeys(studies, 0.0)
    running: list[str] = []
    lock = threading.Lock()  # the callbacks come from the workers' queue thread too
    workers = report_workers()
    progress = progress_bar(console, "%", transient=False)
    with progress:
        task = progress.add_task("reproducing", total=100.0)

        def show() -> None:  # under the lock
            done_pct = sum(share[n] * w[n] for n in studies) * scale
            progress.update(task, description=", ".join(running) or "report", completed=done_pct)

        def start(name: str) -> None:
            with lock:
                running.append(name)
                show()

        def step(name: str, done: int, total: int) -> None:
            with lock:
                share[name] = min(max(done / total, 0.0), 1.0) if total else 0.0
                show()

        def done(name: str, cached: bool, seconds: float) -> None:
            how = "reused from cache" if cached else f"computed in {seconds:.1f} s"
            progress.console.print(f"{name}: {how}")
            with lock:
                share[name] = 1.0
                if name in running:
                    running.remove(name)
                show()

        res = reproduce(
            sc,
            out,
            studies,
            on_start=start,
            on_step=step,
            on_done=done,
            use_cache=not no_cache,
            workers=workers,
            weights=w,
            source=source,
        )
    from pdav.io.output import display_path

    console.print(
        f"wrote {display_path(res.out / 'report.html')} and {display_path(res.out / 'summary.json')}",
        markup=False,
    )
