"""``pdav margins``: gain, phase and disk margins at the plant input, confirmed by simulation."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.console import Console

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table
from pdav.errors import ParameterError

__all__ = ["margins_command", "unconfirmed_verdict"]


def _g(x: float, fmt: str = ".4g") -> str:
    return "none" if x in (0.0, math.inf) or not math.isfinite(x) else format(x, fmt)


def _render(m, con) -> None:
    rows = []
    for c in m.channels:
        db_lo = f" ({20 * math.log10(c.gain_lower):.2f} dB)" if c.gain_lower > 0 else ""
        rows.append((
            c.channel, _g(c.gain_lower) + db_lo, _g(c.gain_upper),
            f"{c.phase_margin:.2f} @ {c.crossover:.0f}", f"{c.delay_margin * 1e3:.3f}",
            f"{c.disk_alpha:.4f}",
        ))  # fmt: skip
    con.print(table(
        f"pdav margins: loop broken at the plant input, desired equilibrium, omega_d = {m.omega_d:g} rad/s",
        ["channel", "gain down to", "gain up to", "PM (deg) @ rad/s", "delay (ms)", "disk alpha"], rows,
    ))  # fmt: skip
    d = m.disk
    con.print(
        f"multi-loop disk margin alpha = {d.alpha:.6f} (brute-force scan {d.alpha_brute_force:.6f}, "
        f"unstructured bound {d.alpha_unstructured:.6f}) at {d.frequency:.4g} rad/s: all channels at once "
        f"tolerate gains in [{d.gain_lower:.4f}, {d.gain_upper:.4f}] "
        f"({20 * math.log10(d.gain_upper):.2f} dB) or phases within +-{d.phase:.2f} deg",
        soft_wrap=True,
    )
    if m.checks:
        check_rows = [(c.margin, c.side, f"{c.setting:.4g} {c.unit}", f"{c.linear_rate:+.4g}",
                       f"{c.measured_rate:+.4g}", "converges" if c.stable else "diverges",
                       "yes" if c.confirmed else "NO") for c in m.checks]  # fmt: skip
        con.print(table(
            "nonlinear confirmation (pdav's plant and control law, RKMK4)",
            ["margin", "side", "setting", "linear rate (1/s)", "measured (1/s)", "run", "as predicted"],
            check_rows,
        ))  # fmt: skip
        verdict = unconfirmed_verdict(m)
        ok = "every margin is confirmed: each run converged or diverged as the linear loop predicts"
        con.print(verdict or ok)


def unconfirmed_verdict(m) -> str:
    """One sentence naming the margins the simulations did not confirm, and what it means
    ("" when every one is confirmed or none was checked)."""
    bad = [c for c in m.checks if not c.confirmed]
    if not bad:
        return ""
    what = ", ".join(f"{c.margin} {c.side}" for c in bad)
    return (
        f"{len(bad)} of {len(m.checks)} margin checks NOT confirmed by simulation ({what}): the linear "
        "margins there do not describe the nonlinear loop; see the table (docs/linear_models.md)"
    )


@app.command("margins")
def margins_command(
    scenario: Path | None = ScenarioOption,
    omega_d: float | None = typer.Option(
        None, "--omega-d", help="Spin omega_d in rad/s (default: the scenario's)."
    ),
    no_check: bool = typer.Option(False, "--no-check", help="Skip the confirming nonlinear simulations."),
    out: Path | None = typer.Option(None, "--out", help="Write margins.png, margin_checks.png, margins.nc."),
    json_: bool = JsonOption,
) -> None:
    """Gain, phase and disk margins of the loop broken at the plant input (torque)."""
    if omega_d is not None and (not math.isfinite(omega_d) or omega_d == 0.0):
        raise ParameterError("--omega-d", omega_d, "must be a finite, nonzero spin in rad/s")
    check_out(out)
    from pdav.analysis.robustness.margins import margins

    sc = get_scenario(scenario)
    console = Console(stderr=True)
    with progress_bar(console) as bar:
        task = bar.add_task("margin checks", total=None)
        res = margins(sc, spin=omega_d, check=not no_check,
                      progress=lambda k, n: bar.update(task, completed=k, total=n))  # fmt: skip

    def write(stage: Path) -> list[str]:
        from pdav.io.output import write_netcdf
        from pdav.plots.margins import write_margin_figures

        names = [p.name for p in write_margin_figures(res, stage)]
        write_netcdf(res.to_xarray(), stage / "margins.nc")
        return names + ["margins.nc"]

    verdict = unconfirmed_verdict(res)
    if verdict:  # also under --json, where the table is not shown: one line on stderr
        import warnings

        warnings.warn(verdict, stacklevel=2)
    publish(res, out, write=write, json_file="margins.json", files="names", json_=json_,
            render=lambda con: _render(res, con))  # fmt: skip
