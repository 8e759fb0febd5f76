"""``pdav linearize`` and ``pdav stability-sweep``: frozen (paper) against true exponents."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import typer
from rich.console import Console

from pdav.analysis.linear.linearize_report import MULTIPLIER_GUARD, multiplier_error
from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, get_scenario, progress_bar
from pdav.cli._output import publish, table
from pdav.errors import ParameterError
from pdav.io.output import atomic_write_text, write_netcdf

__all__ = [
    "linearize_command",
    "stability_sweep_command",
    "parse_range",
    "multiplier_error",
    "MULTIPLIER_GUARD",
]


def _fmt(z: complex, scale: float) -> str:
    """``re +im i``; parts below ``1e-9 * scale`` (rounding) are shown as 0."""
    re = z.real if abs(z.real) > 1e-9 * scale else 0.0
    im = z.imag if abs(z.imag) > 1e-6 * scale else 0.0
    return f"{re:+.6g}" if im == 0.0 else f"{re:+.6g} {im:+.6g}i"


@app.command("linearize")
def linearize_command(
    scenario: Path | None = ScenarioOption,
    which: Literal["desired", "antipodal"] = typer.Option(
        "desired", "--equilibrium", help="Which equilibrium of eq:cle (eq:des or eq:anti)."
    ),
    omega_d: float | None = typer.Option(
        None, "--omega-d", help="Spin omega_d in rad/s (default: the scenario's)."
    ),
    with_floquet: bool = typer.Option(
        False,
        "--floquet",
        help="Also compute the Floquet exponents (monodromy of the nonlinear flow over one spin "
        "period, autodiff through the integrator: seconds). Without it the true exponents are "
        "checked against their closed form.",
    ),
    json_: bool = JsonOption,
) -> None:
    """Eigen-structure of an equilibrium: the paper's frozen A beside the true exponents."""
    if omega_d is not None and (not math.isfinite(omega_d) or omega_d == 0.0):
        raise ParameterError("--omega-d", omega_d, "must be a finite, nonzero spin in rad/s")
    from pdav.analysis.linear.linearize_report import linearize_report

    rep = linearize_report(get_scenario(scenario), which, omega_d, with_floquet=with_floquet)

    def render(con) -> None:
        fro = [complex(z) for z in rep.frozen.eigenvalues]
        tru = [complex(z) for z in rep.body.eigenvalues]
        # third column: the Floquet exponents if computed, else the closed form
        flq = [complex(z) for z in (rep.closed_form if rep.floquet is None else rep.floquet.exponents)]
        scale = max(abs(z) for z in fro + tru)
        rows = []
        for k in range(6):
            adm = "yes" if rep.frozen.admissible[k] else "no"
            mark = "" if rep.body.admissible[k] else " (trivial)"
            rows.append((k + 1, _fmt(fro[k], scale), adm, _fmt(tru[k], scale) + mark, _fmt(flq[k], scale)))
        con.print(
            table(
                f"pdav linearize: {which} equilibrium, omega_d = {rep.spin:g} rad/s; rates in 1/s",
                [
                    "k",
                    "frozen lambda_k (paper)",
                    "adm.",
                    "true exponent (body chart)",
                    "closed form" if rep.floquet is None else "Floquet exponent",
                ],
                rows,
            )
        )
        con.print(
            "adm.: admissible, i.e. the eigenvector satisfies the constraint eq:constr (motion on "
            "S^2 x R^3); (trivial): the mode along the family of equilibria. The lists are each in "
            "their own order; row k of one is not mode k of the other.",
        )
        jc, fl = rep.jacobian, rep.floquet
        checks = [
            ("frozen classification (paper)", rep.frozen.classification),
            ("true classification", rep.classification),
            ("paper A vs autodiff", f"max abs {jc.max_abs_error:.3g}, rel {jc.max_rel_error:.3g}"),
            ("body chart vs closed form", f"max abs {rep.closed_form_error:.3g}"),
            (
                "monodromy checks",
                "not computed (pass --floquet)"
                if fl is None
                else f"FD {fl.fd_rel_error:.2g}, expm(A T) {fl.expm_rel_error:.2g}, "
                f"multipliers vs exp(lambda T) {rep.multiplier_vs_body_rel_error:.2g}",
            ),
        ]
        con.print(table(None, ["check", "result"], checks, show_header=False))

    publish(rep, json_=json_, render=render)


#: most spins one stability sweep takes
MAX_RANGE_POINTS = 10_000


def parse_range(text: str) -> np.ndarray:
    """``START:STOP:N`` -> ``N`` evenly spaced values (inclusive), rad/s."""
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ParameterError(
            "--omega-d", text, "must be START:STOP:N, e.g. 200:4000:20 (rad/s, N points)"
        ) from None
    if n < 1 or not (math.isfinite(start) and math.isfinite(stop)):
        raise ParameterError("--omega-d", text, "needs finite START, STOP and N >= 1")
    if n > MAX_RANGE_POINTS:  # refused before allocating (issue 11)
        raise ParameterError("--omega-d", text, f"N = {n} spins; the limit is {MAX_RANGE_POINTS}")
    vals = np.linspace(start, stop, n)
    if np.any(vals == 0.0):
        raise ParameterError("--omega-d", text, "the range must not contain omega_d = 0")
    return vals


def _cell(v: Any) -> Any:
    # a value not computed (the Floquet column without --floquet) is NaN: an empty cell, the
    # CSV convention for missing (pandas and spreadsheets read it so), not the text "nan"
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.10g}"
    return v


def _csv(rows: Sequence[Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(v) for k, v in r.items()})
    return buf.getvalue()


@app.command("stability-sweep")
def stability_sweep_command(
    omega_d: str = typer.Option(..., "--omega-d", help="Spins START:STOP:N in rad/s."),
    scenario: Path | None = ScenarioOption,
    out: Path | None = typer.Option(None, "--out", help="Write stability_sweep.csv, .nc and .png here."),
    with_floquet: bool = typer.Option(
        False, "--floquet", help="Also compute Floquet exponents at every spin (slower)."
    ),
    json_: bool = JsonOption,
) -> None:
    """Frozen (paper) against true exponents over omega_d, checked by the nonlinear flow."""
    check_out(out)
    from pdav.analysis.summaries import stability_sweep_report

    spins = np.sort(parse_range(omega_d))  # ascending: thresholds are bracketed between neighbours
    sc = get_scenario(scenario)
    console = Console(stderr=True)
    with progress_bar(console) as bar:
        task = bar.add_task("spins", total=spins.size)
        rep = stability_sweep_report(
            sc, spins.tolist(), with_floquet=with_floquet, progress=lambda k, n: bar.update(task, completed=k)
        )

    def write(stage: Path) -> list[str]:
        from pdav.plots.stability import sweep_figure

        atomic_write_text(stage / "stability_sweep.csv", _csv(list(rep.rows)))
        write_netcdf(rep.dataset, stage / "stability_sweep.nc")
        sweep_figure(rep.dataset, stage / "stability_sweep.png")
        return ["stability_sweep.csv", "stability_sweep.nc", "stability_sweep.png"]

    def render(con) -> None:
        rows = [
            (
                f"{r['omega_d']:g}",
                "des" if r["equilibrium"] == "desired" else "anti",
                f"{r['frozen_max_re']:.4g}",
                r["frozen_classification"],
                f"{r['true_max_re']:.4g}",
                r["true_classification"],
                f"{r['nonlinear_rate']:.4g}",
                "yes" if r["frozen_false_instability"] else "",
            )
            for r in rep.rows
        ]
        cols = ["omega_d (rad/s)", "eq.", "frozen max Re (1/s)", "frozen class", "true max Re (1/s)"]
        cols += ["true class", "nonlinear rate (1/s)", "frozen wrong"]
        con.print(table("pdav stability-sweep", cols, rows))
        con.print(
            "eq.: des = desired (eq:des), anti = antipodal (eq:anti); frozen: eq:mat at t = 0 (the "
            "paper's); true: exponents of the spinning equilibrium; nonlinear rate: decay fitted to "
            "the full flow; frozen wrong: the frozen analysis calls a stable equilibrium unstable",
        )
        if rep.critical_spins:
            con.print(
                "frozen analysis of the desired equilibrium turns unstable at omega_d = "
                + ", ".join(f"{c:.4f}" for c in rep.critical_spins)
                + " rad/s; the true exponents do not depend on omega_d",
            )

    publish(rep, out, write=write, json_=json_, render=render)
