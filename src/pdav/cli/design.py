"""``pdav design``: the fastest robust gains for the scenario's hardware (issue 24)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table

__all__ = ["design_command"]


@app.command("design")
def design_command(
    scenario: Path | None = ScenarioOption,
    out: Path | None = typer.Option(
        None, "--out", help="Write design.toml (the scenario with the gains), figures and JSON here."
    ),
    no_check: bool = typer.Option(False, "--no-check", help="Skip the confirmation by simulation."),
    json_: bool = JsonOption,
) -> None:
    """Find the gains that decay fastest under the [design] spec at the scenario's sample
    rate, delay and actuator, or say that none can and what sample rate would."""
    check_out(out)
    from pdav.analysis.robustness.design import design
    from pdav.io.scenario import scenario_digest, scenario_toml

    sc = get_scenario(scenario)
    sc.sampled_implementation  # noqa: B018 - one clear line before any work when it is missing
    console = Console(stderr=True)
    with progress_bar(console) as bar:
        task = bar.add_task("searching the gain plane", total=1.0)
        res = design(sc, confirm=not no_check, progress=lambda f: bar.update(task, completed=f))

    def write(stage: Path) -> list[str]:
        from pdav.io.output import atomic_write_text, write_netcdf
        from pdav.plots.design import write_design_figures

        d = res.designed_scenario()
        header = (
            f"pdav design: the scenario {scenario_digest(sc)[:16]} with the gains that "
            f"{'meet' if res.feasible else 'come closest to'} its [design] spec"
        )
        atomic_write_text(stage / "design.toml", scenario_toml(d, header))
        write_netcdf(res.to_xarray(), stage / "design.nc")
        return ["design.toml", "design.nc", *(p.name for p in write_design_figures(res, stage))]

    def render(con) -> None:
        g, g0 = res.gains, sc.gains
        s_own = "fails the spec" if res.scenario_decay_rate is None else f"{res.scenario_decay_rate:.4g}"
        rows = [
            ("meets the spec", "yes" if res.feasible else "NO: no gains can", ""),
            ("Lambda (1/s^2)", f"{g.Lambda:.4g}", f"{g0.Lambda:.4g}"),
            ("eta (1/s)", f"{g.eta:.4g}", f"{g0.eta:.4g}"),
            ("gamma (1/s)", f"{g.gamma:.4g}", f"{g0.gamma:.4g}"),
            ("worst-case decay rate sigma (1/s)", f"{res.decay_rate:.4g}", s_own),
            ("binds", f"{res.worst_case['kind']} = {res.worst_case['value']:.4g}",
             f"{res.scenario_worst_case['kind']} = {res.scenario_worst_case['value']:.4g}"),
            ("lowest sample rate any gains meet it",
             res.rate_answer, ""),
        ]  # fmt: skip
        c = res.confirmation
        if c is not None:
            conv = "all converge" if c.converged else "NOT all converge"
            rows.append(("manoeuvre at each family's worst (simulated)", conv, ""))
            agree = "agrees" if c.decay_agrees else "DOES NOT agree"
            rows.append(
                ("decay of a 0.1 deg step (simulated, 1/s)", f"{c.measured_decay_rate:.4g} ({agree})", "")
            )
            lim = "" if c.torque_limit is None else f" (limit {max(c.torque_limit):.4g})"
            rows.append(("peak torque of the manoeuvre (N m)", f"{c.peak_torque:.4g}{lim}", ""))
        rows.append(("wall time (s)", f"{res.wall_time:.3g}", ""))
        title = f"pdav design ({res.sample_rate_hz:g} Hz, delay {res.delay_s:g} s)"
        con.print(table(title, ["", ("designed", "right"), ("scenario's", "right")], rows))

    publish(res, out, write=write, json_file="design.json", files="names", json_=json_, render=render)
