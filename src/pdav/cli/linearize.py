"""``pdav linearize`` and ``pdav stability-sweep``: frozen (paper) against true exponents."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from pdav.cli._app import JsonOption, ScenarioOption, app, check_out, emit, get_scenario, progress_bar
from pdav.errors import ParameterError
from pdav.io.output import atomic_write_text, dumps_json, staged_output, write_netcdf

__all__ = [
    "linearize_command",
    "stability_sweep_command",
    "parse_range",
    "linearize_report",
    "multiplier_error",
    "MULTIPLIER_GUARD",
]


def _pairs(z) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.ravel(z)]


#: Multipliers below this fraction of the largest are compared on this scale, not their own.
MULTIPLIER_GUARD = math.sqrt(np.finfo(float).eps)


def multiplier_error(multipliers, exponents_t) -> float:
    """``max_k |mu_k - exp(lambda_k T)| / max(|exp(lambda_k T)|, g)``, ``g`` the guard.

    A relative error per mode, with the guard ``g = MULTIPLIER_GUARD * max_k |exp(lambda_k
    T)|``: a multiplier far below the largest one (``exp(lambda T)`` underflows at low
    spins, where ``T = 2 pi / omega_d`` is long, and the monodromy resolves it only to
    rounding) is compared on that scale instead of being divided by its own (zero) size.
    Computed in logarithms shifted by the largest ``Re(lambda T)``, so that neither side
    underflows nor overflows: no RuntimeWarning and no ``inf``.
    """
    lam_t = np.asarray(exponents_t, dtype=complex)
    mu = np.asarray(multipliers, dtype=complex)
    shift = float(np.max(lam_t.real))
    with np.errstate(all="ignore"):  # log(0) = -inf and exp(-inf) = 0 are intended here
        ref = np.exp(lam_t - shift)  # the largest has modulus 1
        got = np.exp(np.log(mu) - shift)
        err = float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), MULTIPLIER_GUARD)))
    return err if math.isfinite(err) else math.nan


def linearize_report(scenario, which: str, spin: float | None) -> dict:
    """Everything ``pdav linearize --json`` prints, as a dict."""
    from pdav.analysis.floquet import floquet, true_linearization
    from pdav.analysis.linearize import frozen_eigen, jacobian_check
    from pdav.model.equilibria import equilibrium

    eq = equilibrium(scenario, which, spin=spin)
    fe = frozen_eigen(eq)
    body = true_linearization(eq, "body")
    inertial = true_linearization(eq, "inertial")
    jc = jacobian_check(eq.R, eq.omega, eq.ref_state, eq.gains)
    with np.errstate(all="ignore"):  # a long period over- or underflows exp(lambda T) inside
        fl = floquet(eq)
    mult_err = multiplier_error(fl.multipliers, body.eigenvalues * fl.period)
    return {
        "equilibrium": {
            "which": which,
            "omega_d": eq.spin,
            "q": np.asarray(eq.q),
            "omega": np.asarray(eq.omega),
            "R": np.asarray(eq.R),
            "period": fl.period,
            "gains": {
                "Lambda": float(eq.gains.Lambda),
                "eta": float(eq.gains.eta),
                "gamma": float(eq.gains.gamma),
            },
        },
        "frozen": {
            "label": "paper (eq:mat frozen at t = 0)",
            "eigenvalues": _pairs(fe.eigenvalues),
            "eigenvectors": [_pairs(fe.eigenvectors[:, k]) for k in range(6)],
            "admissible": fe.admissible.tolist(),
            "classification": fe.classification,
            "n_stable": fe.n_stable,
            "n_unstable": fe.n_unstable,
            "residual": fe.residual,
        },
        "floquet": {
            "steps": fl.steps,
            "multipliers": _pairs(fl.multipliers),
            "exponents": _pairs(fl.exponents),
            "fd_rel_error": fl.fd_rel_error,
            "expm_rel_error": fl.expm_rel_error,
            "multiplier_vs_body_rel_error": mult_err,
        },
        "body": {
            "eigenvalues": _pairs(body.eigenvalues),
            "eigenvectors": [_pairs(body.eigenvectors[:, k]) for k in range(6)],
            "admissible": body.admissible.tolist(),
            "trivial_mode": body.trivial,
            "classification": body.classification,
            "n_stable": body.n_stable,
            "n_unstable": body.n_unstable,
        },
        "inertial": {"eigenvalues": _pairs(inertial.eigenvalues)},
        "jacobian_check": {"max_abs_error": jc.max_abs_error, "max_rel_error": jc.max_rel_error},
        "classification": body.classification,
    }


def _fmt(z: complex, scale: float) -> str:
    """``re +im i``; parts below ``1e-9 * scale`` (rounding) are shown as 0."""
    re = z.real if abs(z.real) > 1e-9 * scale else 0.0
    im = z.imag if abs(z.imag) > 1e-6 * scale else 0.0
    return f"{re:+.6g}" if im == 0.0 else f"{re:+.6g} {im:+.6g}i"


@app.command("linearize")
def linearize_command(
    scenario: Path | None = ScenarioOption,
    which: str = typer.Option(
        "desired", "--equilibrium", help="Which equilibrium of eq:cle: desired or antipodal."
    ),
    omega_d: float | None = typer.Option(
        None, "--omega-d", help="Spin omega_d in rad/s (default: the scenario's)."
    ),
    json_: bool = JsonOption,
) -> None:
    """Eigen-structure of an equilibrium: the paper's frozen A beside the true exponents."""
    if omega_d is not None and (not math.isfinite(omega_d) or omega_d == 0.0):
        raise ParameterError("--omega-d", omega_d, "must be a finite, nonzero spin in rad/s")
    rep = linearize_report(get_scenario(scenario), which, omega_d)
    if json_:
        emit(dumps_json(rep))
        return
    con = Console()
    eq = rep["equilibrium"]
    t = Table(title=f"pdav linearize: {which} equilibrium, omega_d = {eq['omega_d']:g} rad/s")
    t.add_column("k")
    t.add_column("frozen lambda_k (paper), 1/s")
    t.add_column("adm.")
    t.add_column("true exponent (body chart), 1/s")
    t.add_column("Floquet exponent, 1/s")
    fro = [complex(*p) for p in rep["frozen"]["eigenvalues"]]
    tru = [complex(*p) for p in rep["body"]["eigenvalues"]]
    flq = [complex(*p) for p in rep["floquet"]["exponents"]]
    scale = max(abs(z) for z in fro + tru)
    for k in range(6):
        adm = "yes" if rep["frozen"]["admissible"][k] else "no"
        mark = "" if rep["body"]["admissible"][k] else " (trivial)"
        t.add_row(str(k + 1), _fmt(fro[k], scale), adm, _fmt(tru[k], scale) + mark, _fmt(flq[k], scale))
    con.print(t)
    con.print("(the two lists are each in their own order; row k of one is not mode k of the other)")
    s = Table(show_header=False)
    s.add_row("frozen classification (paper)", rep["frozen"]["classification"])
    s.add_row("true classification", rep["classification"])
    jc = rep["jacobian_check"]
    s.add_row("paper A vs autodiff", f"max abs {jc['max_abs_error']:.3g}, rel {jc['max_rel_error']:.3g}")
    f = rep["floquet"]
    s.add_row(
        "monodromy checks",
        f"FD {f['fd_rel_error']:.2g}, expm(A T) {f['expm_rel_error']:.2g}, "
        f"multipliers vs exp(lambda T) {f['multiplier_vs_body_rel_error']:.2g}",
    )
    con.print(s)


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
    vals = np.linspace(start, stop, n)
    if np.any(vals == 0.0):
        raise ParameterError("--omega-d", text, "the range must not contain omega_d = 0")
    return vals


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in r.items()})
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
    from pdav.analysis.stability import critical_spins, refine_critical_spin, stability_sweep, sweep_table

    spins = parse_range(omega_d)
    sc = get_scenario(scenario)
    console = Console(stderr=True)
    with progress_bar(console) as bar:
        task = bar.add_task("spins", total=spins.size)
        ds = stability_sweep(
            sc, spins, with_floquet=with_floquet, progress=lambda k, n: bar.update(task, completed=k)
        )
    rows = sweep_table(ds)
    crit = []
    w = ds["omega_d"].values
    for c in critical_spins(ds):
        k = int(np.searchsorted(w, c))
        crit.append(refine_critical_spin(sc, float(w[max(k - 1, 0)]), float(w[min(k, w.size - 1)])))
    false_spins = [float(x) for x in w[ds["frozen_false_instability"].sel(equilibrium="desired").values]]
    summary = {
        "omega_d": w,
        "gains": {k: ds.attrs[k] for k in ("Lambda", "eta", "gamma")},
        "frozen_critical_spins": crit,
        "frozen_false_instability_spins": false_spins,
        "rows": rows,
    }
    if out is not None:
        from pdav.analysis.stability import sweep_figure

        with staged_output(out) as stage:
            atomic_write_text(stage / "stability_sweep.csv", _csv(rows))
            write_netcdf(ds, stage / "stability_sweep.nc")
            sweep_figure(ds, stage / "stability_sweep.png")
        console.print(f"wrote {out}/stability_sweep.csv, stability_sweep.nc, stability_sweep.png")
    if json_:
        emit(dumps_json(summary))
        return
    t = Table(title="pdav stability-sweep (rates in 1/s)")
    for col in ("omega_d", "equilibrium", "frozen max Re", "frozen class", "true max Re",
                "true class", "nonlinear rate", "frozen wrong"):  # fmt: skip
        t.add_column(col)
    for r in rows:
        t.add_row(
            f"{r['omega_d']:g}", r["equilibrium"], f"{r['frozen_max_re']:.4g}",
            r["frozen_classification"], f"{r['true_max_re']:.4g}", r["true_classification"],
            f"{r['nonlinear_rate']:.4g}", "yes" if r["frozen_false_instability"] else "",
        )  # fmt: skip
    Console().print(t)
    if crit:
        Console().print(
            "frozen analysis of the desired equilibrium turns unstable at omega_d = "
            + ", ".join(f"{c:.4f}" for c in crit)
            + " rad/s; the true exponents do not depend on omega_d"
        )
