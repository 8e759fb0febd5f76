"""The studies of ``pdav reproduce``, one function per paper section.

Each study takes the scenario and a folder to write into, and returns a :class:`Section`:
its summary (the command's ``--json`` object, for ``summary.json``), a table of pdav's
numbers (beside the paper's where the paper's apply to this scenario, see
:mod:`pdav.report.scenario_text`), its figures with what to see in each, and a plain
statement wherever pdav finds something other than the paper. Every sentence is built
from the scenario and the result objects the analyses return; the "Shown by" commands
are the ones that print the numbers shown (run in the report folder, whose
``scenario.toml`` holds this report's scenario).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from pdav.io.output import atomic_write_text, dumps_json
from pdav.model.params import ReferenceKind, Scenario
from pdav.report.implementing_study import implementing_study
from pdav.report.model import Figure, Finding, Row, Section, bound, difference
from pdav.report.run_study import Study
from pdav.report.scenario_text import Commands, banner, describe_manoeuvre, eq, paper_applies
from pdav.report.study_files import SCENARIO_FILE, captioned

if TYPE_CHECKING:
    from pdav.analysis.tracking.metrics import Spectrum

__all__ = [
    "simulate_study",
    "linearize_study",
    "frequency_study",
    "manifold_study",
    "STUDIES",
    "studies_for",
    "STUDY_COST",
    "SCENARIO_FILE",
    "Progress",
]

#: the resolved scenario, written beside the report; the "Shown by" commands read it

#: a study's sub-step callback: ``progress(done, total)``, in the study's own steps
Progress = Callable[[int, int], None]

#: what each study costs, ``(fixed s, s per simulated s at h = 5 us)``, measured with
#: `pdav reproduce --no-cache` on 2 shared cores (16 Dec 2026, warm on-disk Numba and JAX
#: caches, each study in a worker process, CPU seconds): simulate 5.2 s at 4.5 s of
#: manoeuvre (in process, warm: 1.6 s at 1.1 s and 2.8 s at 4.5 s), frequency 2.2 s (0.75 s
#: and 1.4 s), linearize 4.7 s, manifold 11.7 s, implementing 8.6 s at 4.5 s; a study's
#: first in its process pays the imports (about 1-2 s). With one BLAS thread per worker
#: (pdav.report.workers.WORKER_ENV), one run: 2.6, 1.9, 2.7, 11.4 and 10.4 s; wall 16.6 s
#: for the whole report (28 s in one process). The one progress bar weighs the
#: studies by these, so its ETA holds, and the workers take the largest first.
STUDY_COST = {
    "simulate": (3.6, 0.35),
    "linearize": (4.7, 0.0),
    "frequency": (1.4, 0.19),
    "manifold": (11.7, 0.0),
    "implementing": (7.7, 0.2),
    "design": (9.0, 0.2),  # the plane, the lowest rate, the rate curve, the simulations (24 Dec 2026)
}


def study_weights(sc: Scenario, studies: Mapping[str, Callable] | None = None) -> dict[str, float]:
    """Expected seconds of each study for ``sc`` (the tracking studies grow with the manoeuvre):
    those of :data:`STUDY_COST`, or with ``studies`` of each of them, a study outside it
    weighing its ``weight`` attribute (the Monte Carlo study's) or 1."""
    seconds = sc.reference.duration * (5e-6 / sc.integrator.step)
    w = {name: fixed + per_s * seconds for name, (fixed, per_s) in STUDY_COST.items()}
    if studies is None:
        return w
    return {
        name: w[name] if name in w else float(getattr(study, "weight", 1.0))
        for name, study in studies.items()
    }


def _cmd(sc: Scenario) -> Commands:
    return Commands.for_scenario(sc, SCENARIO_FILE)


def _tick(progress: Progress | None, done: int, total: int) -> None:
    if progress is not None:
        progress(done, total)


def simulate_study(sc: Scenario, out: Path, progress: Progress | None = None) -> Section:
    """Sec. IV, Fig. 2: the tracking case, with the other reference kind beside it."""
    from pdav.analysis.tracking.metrics import spectra, tracking_summary
    from pdav.integrate.simulate import simulate
    from pdav.io.output import write_netcdf
    from pdav.plots.tracking import fig2_panels

    cmd = _cmd(sc)
    total = 2 * sc.reference.duration
    res = simulate(
        sc, progress=lambda t, _: _tick(progress, int(1000 * t), int(1000 * total)), loop="continuous"
    )
    spec = spectra(res)
    summary = tracking_summary(res, spec)
    write_netcdf(res.to_xarray(), out / "simulation.nc")
    atomic_write_text(out / "simulate.json", dumps_json(summary.to_dict()))
    paths = fig2_panels(res, spec, out)
    other_kind: ReferenceKind = "consistent" if sc.reference.kind == "paper" else "paper"
    other_sc = dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, kind=other_kind))
    d = sc.reference.duration
    other = tracking_summary(
        simulate(
            other_sc,
            progress=lambda t, _: _tick(progress, int(1000 * (d + t)), int(1000 * total)),
            loop="continuous",
        )
    )
    summary_all = {
        **summary.to_dict(),
        f"{other_kind}_reference": {
            "max_pointing_error_percent": other.max_pointing_error_percent,
            "max_spin_error": other.max_spin_error,
            "max_torque": other.max_torque,
        },
    }
    paper = paper_applies(sc, "tracking")
    comps = ", ".join(f"{c:.3g}" for c in summary.max_torque_components)
    psi, ew, umax = summary.max_pointing_error_percent, summary.max_spin_error, summary.max_torque
    rows = [
        Row(
            "max pointing error Psi% = 100 Psi/2 (eq:psi) over every step",
            "below 8e-5 %" if paper else "",
            f"{psi:.4g} %",
            bound(8e-5, psi) if paper else "",
        ),
        Row(
            "max spin error |e_omega3| (eq:eo)",
            "below 6e-3 rad/s" if paper else "",
            f"{ew:.4g} rad/s",
            bound(6e-3, ew) if paper else "",
        ),
        Row(
            "max control torque |u| (eq:u)",
            "up to about 0.2 N m (read off Fig. 2d)" if paper else "",
            f"{umax:.4g} N m",
            difference(0.2, umax, "N m") if paper else "",
            f"per axis max |u1|, |u2|, |u3| = {comps} N m",
        ),
        Row(
            "SO(3) drift max |R^T R - I| (dimensionless)",
            "not reported" if paper else "",
            f"{summary.orthogonality_error:.2g}",
            "",
            "how far the integrated R is from a rotation",
        ),
        Row(
            f"max Psi% with the {other_kind} reference",
            "not reported" if paper else "",
            f"{other.max_pointing_error_percent:.3g} %",
            "",
            "docs/design.md item 3: the dynamically consistent reference",
        ),
    ]
    paper_captions = {
        "fig2a_pointing.png": "Fig. 2a: attitude manoeuvre with projections (green)",
        "fig2b_errors.png": "Fig. 2b: top, percentage pointing error; bottom, propeller spin error",
        "fig2c_rates.png": "Fig. 2c: precession rate (top), nutation rate (middle), their FFTs (bottom)",
        "fig2d_torque.png": "Fig. 2d: control effort",
    }
    fallback = {
        "fig2a_pointing.png": "pointing path q(t) on the unit sphere S^2, q_d dashed",
        "fig2b_errors.png": "Psi% (%) and e_omega3 (rad/s) against time (s)",
        "fig2c_rates.png": "Euler 3-1-3 rates (rad/s) by eq:omegaeuler and their Hann amplitude spectra",
        "fig2d_torque.png": "control torque u1, u2, u3 and |u| in body axes (N m)",
    }
    figures = [
        captioned(out, p.name, paper_captions.get(p.name, "(no counterpart)"), fallback.get(p.name, p.name))
        for p in paths
    ]
    lit, cons = (summary, other) if sc.reference.kind == "paper" else (other, summary)
    findings = [
        Finding(
            "With the paper's literal reference (R_d without spin, omega_d = spin e3) the sliding "
            f"variable s ({eq('eq:S')}) is driven by R_d's rotation; with a dynamically consistent "
            "reference ds/dt = -gamma s holds exactly and the pointing error falls to the numerical floor.",
            f"max Psi% {lit.max_pointing_error_percent:.3g} % (literal) against "
            f"{cons.max_pointing_error_percent:.3g} % (consistent), this scenario; the decay test "
            "tests/test_closed_loop.py::test_sliding_variable_decays_exactly_with_a_consistent_reference",
            cmd("simulate", "--json", "--reference", other_kind),
        )
    ]
    return Section(
        key="simulate",
        title="IV. The tracking case (Fig. 2)",
        intro=(
            f"Manoeuvre: {describe_manoeuvre(sc)}. Integrated with {res.method} at h = {res.step:g} s "
            f"({res.steps} steps, {res.wall_time:.2f} s of integration); maxima are taken over every step. "
            f"Shown by: {cmd('simulate', '--json')}"
        ),
        summary=summary_all,
        rows=rows,
        figures=figures,
        findings=findings,
        files=["simulation.nc", "simulate.json"],
        banner=banner(sc, ["tracking"]),
    )


def _decimated_spectrum(f, a, keep: tuple[float, float], n: int = 600):
    """``f, a`` with every bin inside ``keep`` (Hz) and, outside it, the largest value of
    each of about ``n`` blocks: what a screen can show, peaks kept (the full spectrum stays
    in simulation.nc, from which it is recomputed)."""
    import numpy as np

    inside = (f >= keep[0]) & (f <= keep[1])
    idx = [np.flatnonzero(inside)]
    rest = np.flatnonzero(~inside)
    if rest.size:
        block = max(1, rest.size // n)
        for k in range(0, rest.size, block):
            chunk = rest[k : k + block]
            idx.append(chunk[[int(np.argmax(a[chunk]))]])
    sel = np.unique(np.concatenate(idx))
    return f[sel], a[sel]


def _spectrum_figures(
    spec: Mapping[str, Spectrum],
    out: Path,
    line_hz: float,
    line_label: str,
    est_hz: float,
    paper_hz: float | None,
) -> list[Figure]:
    """Spectra around the nutation band: the PNG (:func:`pdav.plots.spectra.spectra_lines_png`)
    and an interactive plotly figure of the same signals, decimated to what a screen shows."""
    import numpy as np
    import plotly.graph_objects as go

    from pdav.plots.spectra import DEFAULT_SIGNALS, signal_unit, spectra_lines_png

    spectra_lines_png(spec, out / "spectra_lines.png", est_hz, paper_hz)
    lo, hi = 0.45 * line_hz, 1.1 * line_hz
    pfig = go.Figure()
    for n in (n for n in DEFAULT_SIGNALS if n in spec):
        sp = spec[n]
        fd, ad = _decimated_spectrum(sp.freqs, np.maximum(sp.amplitude, 1e-16), (lo, hi))
        pfig.add_trace(go.Scatter(x=fd, y=ad, name=f"{n} ({signal_unit(n)})", mode="lines"))
    pfig.add_vline(x=line_hz, line_dash="dash", line_color="red")
    pfig.add_vline(x=est_hz, line_dash="dot", line_color="green")
    pfig.update_layout(
        title=(
            f"Hann amplitude spectra; red: {line_label}, green: eq:freqest {est_hz:.2f} Hz"
            if paper_hz is not None
            else f"Hann amplitude spectra; red/green: the line eq:freqest predicts, {est_hz:.2f} Hz"
        ),
        xaxis={"title": "f (Hz)", "range": [lo, hi]},
        yaxis={"title": "amplitude (rad/s or N m)", "type": "log"},
    )
    atomic_write_text(out / "spectra_lines.plotly.json", pfig.to_json())
    paper = "Fig. 2c bottom: precession and nutation frequency by FFT (318.6454 Hz)"
    return [
        captioned(
            out,
            "spectra_lines.png",
            paper,
            f"amplitude spectra near {line_hz:.4g} Hz (dashed red, {line_label}); where a panel shows "
            "only the floor at the mark, that signal has no such line",
        ),
        Figure(
            "spectra_lines.plotly.json",
            "(no counterpart)",
            "the same spectra, interactive (zoom in; outside the band each point is the largest "
            "of its block of bins)",
        ),
    ]


def frequency_study(sc: Scenario, out: Path, progress: Progress | None = None) -> Section:
    """Sec. VI: the nutation estimate eq:freqest against every measured line."""
    from pdav.analysis.linear.frequency import PAPER_ESTIMATE_HZ, PAPER_FFT_HZ
    from pdav.analysis.linear.frequency_report import frequency_report

    cmd = _cmd(sc)
    total = sc.reference.duration
    rep = frequency_report(sc, progress=lambda t, _: _tick(progress, int(1000 * t), int(1000 * total)))
    atomic_write_text(out / "frequency.json", dumps_json(rep.to_dict()))
    est = rep.estimate
    paper_est = paper_applies(sc, "estimate")
    paper_run = paper_applies(sc, "tracking")
    line_label = (
        f"paper's FFT line {PAPER_FFT_HZ} Hz" if rep.paper_spin else f"eq:freqest line {rep.line_hz:.2f} Hz"
    )
    figures = _spectrum_figures(
        rep.spectra, out, rep.line_hz, line_label, est.nutation_hz, PAPER_FFT_HZ if rep.paper_spin else None
    )
    line = rep.line_by_signal

    unit = {"theta_dot": "rad/s", "theta_dot_psi_reversed": "rad/s", "u3": "N m"}

    def at_line(name: str) -> str:
        e = line.get(name)
        if not e:
            return "not measured"
        u = unit.get(name, "")
        if e["present"]:
            return f"line at {e['nearest_hz']:.4f} Hz (amplitude {e['amplitude']:.3g} {u})"
        top = e.get("strongest_line")
        strongest = (
            f"strongest line of the signal {top:.2g} {u}"
            if top is not None and top == top
            else "no line stands out of the signal's floor anywhere"
        )
        return f"absent: band median {e['band_floor']:.2g} {u}, {strongest}"

    def lines_of(name: str) -> str:
        pk = rep.spectra[name].peaks[:2] if name in rep.spectra else ()
        return " and ".join(f"{p.hz:.2f} Hz" for p in pk) or "none resolved"

    res_hz = rep.spectra["omega1"].resolution_hz
    rows = [
        Row(
            f"mu_1 = Im lambda_1 (desired, frozen {eq('eq:mat')}), rad/s",
            "1.0055e3 rad/s" if paper_est else "",
            f"{est.mu_1:.4f} rad/s",
            difference(1005.5, est.mu_1, "rad/s") if paper_est else "",
        ),
        Row(
            f"f_n = (omega_d + mu_1)/(2 pi), {eq('eq:freqest')}",
            f"{PAPER_ESTIMATE_HZ} Hz" if paper_est else "",
            f"{est.nutation_hz:.4f} Hz",
            difference(PAPER_ESTIMATE_HZ, est.nutation_hz, "Hz") if paper_est else "",
            "the paper truncates 319.185" if paper_est else f"at omega_d = {est.omega_d:g} rad/s",
        ),
        Row(
            f"line at {rep.line_hz:.4f} Hz in theta_dot ({eq('eq:omegaeuler')} as printed), {unit['theta_dot']}",
            f"{PAPER_FFT_HZ} Hz" if paper_run else "",
            at_line("theta_dot"),
            "",
            f"bin width {line.get('theta_dot', {}).get('resolution_hz', res_hz):.3g} Hz; "
            "amplitudes in rad/s; band median: the floor within 5 Hz",
        ),
        Row(
            "the same, theta_dot with psi's sign reversed, rad/s",
            f"{PAPER_FFT_HZ} Hz" if paper_run else "",
            at_line("theta_dot_psi_reversed"),
            "",
            f"a doublet around 2 omega_d/(2 pi) = {2 * est.omega_d / 6.283185307179586:.2f} Hz",
        ),
        Row("u3 (spin torque), N m", "not reported" if paper_run else "", at_line("u3")),
        Row(
            "peak torque |u|",
            "up to about 0.2 N m" if paper_run else "",
            f"{rep.torque.peak_torque_simulated:.4g} N m",
            difference(0.2, rep.torque.peak_torque_simulated, "N m") if paper_run else "",
            f"analytic prediction {rep.torque.peak_torque_predicted:.4g} N m",
        ),
    ]
    for name in ("omega1", "u1", "u2", "u3"):
        pk = rep.spectra[name].peaks[:2]
        rows.append(
            Row(
                f"strongest lines of {name}, Hz",
                "not reported" if paper_run else "",
                ", ".join(f"{p.hz:.3f} Hz" for p in pk) or "none resolved",
            )
        )
    dv = rep.derivation_vs_expm
    th, rev = at_line("theta_dot"), at_line("theta_dot_psi_reversed")
    present = line.get("theta_dot", {}).get("present", False)
    findings = [
        Finding(
            (
                f"The paper's {PAPER_FFT_HZ} Hz line does not appear in theta_dot computed with "
                f"{eq('eq:omegaeuler')} as printed (Euler 3-1-3, R = Rz(phi) Rx(theta) Rz(psi))"
                if rep.paper_spin
                else f"At omega_d = {est.omega_d:g} rad/s the line eq:freqest predicts ({rep.line_hz:.2f} Hz) "
                f"is {'present' if present else 'absent'} in theta_dot computed with {eq('eq:omegaeuler')} as "
                "printed (Euler 3-1-3, R = Rz(phi) Rx(theta) Rz(psi))"
            )
            + (
                " and a perfect controller model"
                if rep.controller_is_plant
                else " (this scenario's controller model differs from the plant)"
            )
            + ". The strongest lines of theta_dot with psi's sign reversed are at "
            + lines_of("theta_dot_psi_reversed")
            + f", about 2 omega_d/(2 pi) = {est.omega_d / 3.141592653589793:.2f} Hz; "
            f"the estimate {est.nutation_hz:.2f} Hz is not their centre.",
            f"theta_dot as printed: {th}; psi reversed: {rev}",
            cmd("frequency", "--json"),
        ),
        Finding(
            f"{eq('eq:solreexp')} as printed omits the decay exp(pi_k t), and the product-to-sum step "
            "swaps the sign of D2; corrected, every step of the derivation matches expm(A t) x0, and "
            "the omega_d - mu_1 tone vanishes because v1 is circular.",
            f"relative error against expm: {eq('eq:solreexp')} as printed {dv['eq:solreexp_as_printed']:.2g}, "
            f"corrected {dv['eq:solreexp']:.2g}; two tones as printed {dv['two_tone_as_printed']:.2g}, "
            f"corrected {dv['two_tone_corrected']:.2g}",
            cmd("frequency", "--json") + "  (key derivation_vs_expm)",
        ),
    ]
    from pdav.analysis.linear.frequency import EULER_CONVENTION

    return Section(
        key="frequency",
        title="VI. Precession/nutation frequency estimation",
        intro=(
            f"The estimate {eq('eq:freqest')} from the frozen linearization at the desired equilibrium "
            f"(omega_d = {est.omega_d:g} rad/s), its derivation rebuilt as code and checked against "
            f"expm(A t), and the measured lines of every signal of this scenario's tracking run "
            f"({rep.duration:g} s sampled at {rep.sample_rate:g} Hz, bin width fs/N = {res_hz:.3g} Hz; "
            f"Euler {EULER_CONVENTION}). A 'line' is a Hann-interpolated local maximum of the "
            "amplitude spectrum. Shown by: " + cmd("frequency", "--json")
        ),
        summary=rep.to_dict(),
        rows=rows,
        figures=figures,
        findings=findings,
        files=["frequency.json"],
        banner=banner(sc, ["estimate", "tracking"]),
    )


#: the paper's printed frozen eigenvalues (Sec. des and Sec. anti), units 1/s
PAPER_EIGENVALUES = {
    "desired": [complex(-14.1, 1005.5), complex(-2569.3, 5.5), 0.0, -500.0],
    "antipodal": [complex(-783.6, 751.3), complex(2367.0, 248.7), 0.0, -500.0],
}


def _fmt_z(z: complex) -> str:
    if abs(z.imag) < 1e-6 * max(1.0, abs(z)):
        return f"{z.real:.4f}"
    return f"{z.real:.4f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.4f}i"


def _printed_z(z: complex) -> str:
    """A printed eigenvalue with the digits the paper gives (no padding zeros)."""
    if z.imag == 0.0:
        return f"{z.real:g}"
    return f"{z.real:g} {'+' if z.imag >= 0 else '-'} {abs(z.imag):g}i"


def linearize_study(sc: Scenario, out: Path, progress: Progress | None = None) -> Section:
    """Secs. V-VII: eq:mat at both equilibria, frozen (paper) against the true exponents."""
    import numpy as np

    from pdav.analysis.linear.linearize_report import linearize_report
    from pdav.analysis.linear.stability import frozen_threshold, report_spins
    from pdav.analysis.summaries import stability_sweep_report
    from pdav.io.output import write_netcdf
    from pdav.plots.stability import sweep_figure

    cmd = _cmd(sc)
    start, stop, n_spins = report_spins(sc)
    spins = np.linspace(start, stop, n_spins)
    n_steps = 2 + spins.size
    reps = {}
    for k, w in enumerate(("desired", "antipodal")):
        reps[w] = linearize_report(sc, w, None, with_floquet=True)
        _tick(progress, k + 1, n_steps)
    paper = paper_applies(sc, "linearization")
    rows: list[Row] = []
    for which, rep in reps.items():
        frozen = [complex(z) for z in rep.frozen.eigenvalues]
        for k, pz in enumerate(PAPER_EIGENVALUES[which]):
            z = frozen[k]
            d = abs(z - pz)
            rows.append(
                Row(
                    f"{which}: lambda_{k + 1} (frozen {eq('eq:mat')}), 1/s",
                    _printed_z(complex(pz)) if paper else "",
                    _fmt_z(z),
                    (f"|difference| {d:.3g} 1/s" + (" (within the printed rounding)" if d <= 0.05 else ""))
                    if paper
                    else "",
                    "lambda_5,6 are the conjugates of lambda_1,2",
                )
            )
        rows.append(
            Row(
                f"{which}: classification",
                ("stable focus" if which == "desired" else "saddle") if paper else "",
                f"frozen: {rep.frozen.classification}; true: {rep.classification}",
            )
        )
        true = sorted((complex(z) for z in rep.body.eigenvalues), key=lambda z: z.real)
        rows.append(
            Row(
                f"{which}: true exponents (body frame, = Floquet), 1/s",
                "not computed" if paper else "",
                ", ".join(_fmt_z(z) for z in true),
                "",
                f"Floquet multipliers against exp(lambda T): relative error "
                f"{rep.multiplier_vs_body_rel_error:.1g}",
            )
        )
        rows.append(
            Row(
                f"{which}: printed A against automatic differentiation, 1/s",
                "(A derived by hand)" if paper else "",
                f"max abs difference {rep.jacobian.max_abs_error:.2g}",
            )
        )
    atomic_write_text(out / "linearize.json", dumps_json({w: r.to_dict() for w, r in reps.items()}))
    sweep = stability_sweep_report(
        sc, spins.tolist(), refine=True, progress=lambda k, n: _tick(progress, 2 + k, n_steps)
    )  # refined by Brent's method between grid spins: a few frozen eigenproblems, 0.2 s
    ds = sweep.dataset
    sweep_figure(ds, out / "stability_sweep.png")
    write_netcdf(ds, out / "stability_sweep.nc")
    g = sc.gains
    threshold = frozen_threshold(sc)
    spin = abs(sc.reference.spin)
    fmt = lambda r: ", ".join(_fmt_z(complex(z)) for z in r.body.eigenvalues)  # noqa: E731
    findings = [
        Finding(
            "The body spins at the equilibria, so they are relative equilibria and A(t) is periodic; the "
            f"eigenvalues of {eq('eq:mat')} frozen at one instant are not the characteristic exponents. The "
            "true exponents (Floquet multipliers of the nonlinear flow over one spin period, and the "
            "time-invariant linearization in body coordinates, which agree) are 0, -gamma (x3) and "
            "-Lambda/eta (x2) at the desired equilibrium, a stable node for every spin, and 0, -gamma (x3), "
            "+(Lambda + 2)/eta (x2) at the antipodal one, a saddle.",
            f"desired true: {fmt(reps['desired'])}; antipodal true: {fmt(reps['antipodal'])} (1/s); "
            "Floquet multipliers agree with exp(lambda T) to "
            f"{reps['desired'].multiplier_vs_body_rel_error:.1g}",
            cmd("linearize", "--floquet", "--json")
            + "; "
            + cmd("linearize", "--equilibrium", "antipodal", "--floquet", "--json"),
        ),
        Finding(
            f"The frozen analysis calls the desired equilibrium unstable for |omega_d| > "
            f"sqrt(gamma Lambda/eta) = {threshold:.4f} rad/s (this scenario's spin {spin:g} rad/s is "
            f"{_relative(spin, threshold)}; near that threshold the frozen Re lambda_1 is small); the "
            "nonlinear flow decays at -gamma at every spin.",
            (
                "frozen critical spin (Brent's method between the grid spins) "
                + ", ".join(f"{c:.4f}" for c in sweep.critical_spins)
                + " rad/s"
                if sweep.critical_spins
                else f"no frozen critical spin between {start:g} and {stop:g} rad/s"
            )
            + (
                "; frozen-unstable but nonlinearly stable at omega_d = "
                + ", ".join(f"{w:.4g}" for w in sweep.false_instability_spins)
                + " rad/s"
                if sweep.false_instability_spins
                else "; no spin of the grid where the frozen analysis is wrong about the flow"
            ),
            cmd("stability-sweep", "--omega-d", f"{start:g}:{stop:g}:{n_spins}", "--json"),
        ),
    ]
    figures = [
        captioned(
            out,
            "stability_sweep.png",
            "(no counterpart: the paper analyses omega_d = 1000 rad/s only)",
            "frozen eq:mat against true exponents and the nonlinear decay rate (1/s) over the spin (rad/s)",
        )
    ]
    summary = {
        "desired": reps["desired"].to_dict(),
        "antipodal": reps["antipodal"].to_dict(),
        "stability_sweep": {
            "omega_d": spins,
            "frozen_critical_spins": list(sweep.critical_spins),
            "frozen_false_instability_spins": list(sweep.false_instability_spins),
            "rows": [dict(r) for r in sweep.rows],
        },
    }
    return Section(
        key="linearize",
        title="V-VII. Linearization and eigen-structure of both equilibria",
        intro=(
            f"{eq('eq:mat')} evaluated at the desired ({eq('eq:des')}) and antipodal ({eq('eq:anti')}) "
            f"equilibria with this scenario's gains (Lambda = {g.Lambda:g} 1/s^2, eta = {g.eta:g} 1/s, "
            f"gamma = {g.gamma:g} 1/s) and spin omega_d = {sc.reference.spin:g} rad/s; eigenvectors "
            f"unit-norm with the paper's phase; the printed A checked against automatic differentiation of "
            f"{eq('eq:cld')}; then the true exponents of the spinning equilibria. 'Frozen': A(t) taken at "
            "t = 0 as the paper does; 'true': the characteristic exponents of the periodic A(t). "
            "Shown by: " + cmd("linearize", "--floquet", "--json")
        ),
        summary=summary,
        rows=rows,
        figures=figures,
        findings=findings,
        files=["linearize.json", "stability_sweep.nc"],
        banner=banner(sc, ["linearization"]),
    )


def _relative(x: float, ref: float) -> str:
    """Where ``x`` lies against ``ref`` in words: "2.0 % below it", "4.47 times it"."""
    r = x / ref
    if r >= 2.0 or r <= 0.5:
        return f"{r:.3g} times it"
    return f"{100 * abs(r - 1):.1f} % {'above' if r >= 1 else 'below'} it"


def _stay(c, t_forward: float) -> str:
    """A comparison's median stay near the saddle in words (ms)."""
    x = 1e3 * c.median_time_leaving
    return f"{x:.2f} ms" if math.isfinite(x) else f"beyond the {1e3 * t_forward:.4g} ms window"


def _leave(c, t_forward: float) -> str:
    x = 1e3 * c.median_time_leaving
    return (
        f"after a median {x:.2f} ms" if math.isfinite(x) else f"none of them within {1e3 * t_forward:.4g} ms"
    )


def _median(xs) -> float:
    import numpy as np

    a = np.asarray([x for x in xs if x is not None], dtype=float)
    a = a[np.isfinite(a)]  # a path without the event (no crossing, never left) has none
    return float(np.median(a)) if a.size else float("nan")


def _or(x: float, fmt: str, missing: str) -> str:
    """``x`` formatted, or the words for its absence (never "nan" in a report)."""
    return format(x, fmt) if math.isfinite(x) else missing


#: at most this many samples per path in an interactive sphere (a screen shows no more)
SPHERE_SAMPLES = 800


def _thin(q, spin, n: int = SPHERE_SAMPLES):
    """Every k-th sample (and the last) so that a path has at most ``n`` samples."""
    import numpy as np

    m = q.shape[1]
    idx = np.unique(np.r_[np.arange(0, m, max(1, -(-m // n))), m - 1])
    return q[:, idx], spin[:, idx]


def _steps(*summaries) -> str:
    """The flows' steps in words: one value, or each where the default was shortened."""
    steps = sorted({round(x, 15) for m in summaries for x in (m.step, m.forward_step)})
    if len(steps) == 1:
        return f"{steps[0]:g} s"
    return (
        ", ".join(f"{x:.3g}" for x in steps)
        + " s (the default step, shortened for the flows that turn fastest)"
    )


def _window_words(sc: Scenario) -> str:
    """Why the section's windows are not the paper's, when they are not."""
    from pdav.model.time_scales import time_scale

    if all(time_scale(sc.gains, w) == 1.0 for w in ("gamma", "sliding")):
        return ""
    return (
        " (the paper's windows scaled to this loop's rates: as many time constants 1/gamma, "
        "eta/Lambda as the paper's gains give)"
    )


def manifold_study(sc: Scenario, out: Path, progress: Progress | None = None) -> Section:
    """Sec. VIII: flows near the saddle's stable manifold and into the desired focus."""
    from pdav.analysis.flows import manifold as mf
    from pdav.io.output import write_netcdf
    from pdav.plots.manifold import manifold_figures
    from pdav.plots.sphere import sphere_figure

    cmd = _cmd(sc)
    saddle_run = mf.analyse(sc, "antipodal", "paper")
    _tick(progress, 1, 3)
    focus_run = mf.analyse(sc, "desired")
    _tick(progress, 2, 3)
    st_paper, st_focus = saddle_run.study, focus_run.study
    saddle, focus = saddle_run.summary, focus_run.summary
    write_netcdf(mf.flows_dataset(st_paper), out / "flows_saddle.nc")
    write_netcdf(mf.flows_dataset(st_focus), out / "flows_focus.nc")
    manifold_figures(st_paper, out, html=False)
    manifold_figures(st_focus, out, html=False)
    b, fb = st_paper.backward, st_focus.backward
    atomic_write_text(
        out / "saddle_backward.plotly.json",
        sphere_figure(
            *_thin(b.q, b.spin), title="backward flow from eq:elocs (paper points, v4), colour = spin (rad/s)"
        ).to_json(),
    )
    atomic_write_text(
        out / "focus_backward.plotly.json",
        sphere_figure(
            *_thin(fb.q, fb.spin), title="backward flow from eq:deslocs, colour = spin (rad/s)"
        ).to_json(),
    )
    atomic_write_text(
        out / "manifold.json", dumps_json({"antipodal": saddle.to_dict(), "desired": focus.to_dict()})
    )
    _tick(progress, 3, 3)
    paper = paper_applies(sc, "flows")
    so, fo = saddle.observations, focus.observations
    cmp = saddle.comparison
    lim = saddle.precision_limit
    # mf.analyse always gives the observations; the comparison and the precision limit are
    # the antipodal saddle's, which saddle_run is
    assert so is not None and fo is not None and cmp is not None and lim is not None
    spin = sc.reference.spin
    pitch = _median(so["backward_spiral_pitch"])
    first_crossing = abs(_median(fo["backward_first_equator_time"]))
    trs = saddle.trajectories
    rows = [
        Row(
            "saddle, backward: log-spiral pitch |d ln(rho)/d phi| near the saddle (dimensionless)",
            "approximately logarithmic spirals" if paper else "",
            _or(pitch, ".4f", "not fitted (no path has 8 samples in the band)"),
            "",
            f"true prediction gamma/omega_d = {so['predicted_pitch_true'][0]:.4g}; "
            f"frozen {so['predicted_pitch_frozen'][0]:.4g}",
        ),
        Row(
            f"saddle, backward: turns about the pole by t = {saddle.t_max:.4g} s",
            "wrap around S^2 in an intricate manner" if paper else "",
            f"{min(so['backward_azimuth_turns']):.3g} to {max(so['backward_azimuth_turns']):.3g} turns",
            "",
            f"equator crossings per path: {so['backward_equator_crossings']}",
        ),
        Row(
            "saddle: spin at the forward flows' closest approach, rad/s",
            f"converges to -omega_d = {-spin:g} rad/s" if paper else "",
            f"{min(so['forward_from_sample_spin_at_min']):.2f} to "
            f"{max(so['forward_from_sample_spin_at_min']):.2f} rad/s",
        ),
        Row(
            f"saddle, forward from the paper's points: closest approach d ({eq('eq:dmet')})",
            "very close to the saddle" if paper else "",
            f"median {cmp['paper'].median_min_distance:.3g}",
            "",
            f"they leave (d > {saddle.leave_distance:g}) " + _leave(cmp["paper"], saddle.t_forward),
        ),
        Row(
            "saddle, forward: final distance d to the desired equilibrium",
            "converges to the desired" if paper else "",
            f"max {max(t.forward_from_sample.final_distance_to_desired for t in trs):.2g}",
        ),
        Row(
            "pdav's true-subspace points: closest approach d / stay (ms)",
            "(not in the paper)" if paper else "",
            f"median {cmp['true'].median_min_distance:.3g} / "
            + _or(
                1e3 * cmp["true"].median_time_leaving, ".2f", f"none leaves by {1e3 * saddle.t_forward:.4g}"
            )
            + " ms",
            "",
            f"double-precision bound on the stay {1e3 * lim['max_time_near_saddle']:.2f} ms",
        ),
        Row(
            "focus, backward: first equator crossing, s",
            "between Fig. 5b (t = 0.0068 s) and 5c (t = 0.0083 s)" if paper else "",
            f"t = {first_crossing:.4f} s"
            if math.isfinite(first_crossing)
            else f"no path crosses the equator by t = {focus.t_max:.4g} s",
        ),
        Row(
            f"focus, backward: spin at t = {focus.t_max:.4g} s, rad/s",
            "changes sign past the equator, then begins to increase" if paper else "",
            f"{min(fo['backward_spin_at_t_max']):.1f} to {max(fo['backward_spin_at_t_max']):.1f} rad/s",
            "",
            f"spin range along the flows {fo['backward_spin_range'][0]:.1f} to "
            f"{fo['backward_spin_range'][1]:.1f} rad/s",
        ),
    ]

    def times(paper_times, which: str) -> str:
        # the paper's snapshots, and this loop's counterparts where its gains differ
        mine = mf.snapshot_times(sc, which)
        text = ", ".join(f"{t:g}" for t in paper_times)
        if mine != tuple(paper_times):
            text += " (this loop's counterparts: " + ", ".join(f"{t:.4g}" for t in mine) + ")"
        return text

    times3, times5 = times(mf.FIG3_TIMES, "antipodal"), times(mf.FIG5_TIMES, "desired")
    spec = [
        ("saddle_backward.png", f"Fig. 3a-f: backward flow from eq:elocs at t = {times3} s (both sides)",
         "backward flow phi^-t of the points near the saddle, snapshots and both sides of S^2"),
        ("saddle_backward.plotly.json", "Fig. 3 (interactive counterpart)",
         "rotate to look behind the sphere; colour = spin (rad/s)"),
        ("saddle_forward_from_sample.png", "Fig. 4a: forward flow from the points p_s on S^2",
         "forward flow phi^t from the sampled points"),
        ("saddle_distance.png", "Fig. 4b: eq:dmet to the saddle along the forward flow",
         f"distance d to (-q_d, -omega_d); the threshold {saddle.leave_distance:g} marks leaving"),
        ("saddle_distance_desired.png", "(no counterpart)",
         "distance d to the desired equilibrium along the forward flow from the saddle's points"),
        ("saddle_forward_from_backward.png", "(Sec. fcse: the forward check of backward-computed points)",
         "forward flow from phi^-t_max of the points: the unstable direction amplifies rounding, so it "
         "cannot return to the saddle"),
        ("focus_backward.png", f"Fig. 5a-e: backward flow from eq:deslocs at t = {times5} s and detail near -q_d",
         "backward flow of the points near the desired equilibrium"),
        ("focus_backward.plotly.json", "Fig. 5 (interactive counterpart)",
         "rotate to look behind the sphere; colour = spin (rad/s)"),
        ("focus_forward_from_sample.png", "(no counterpart)",
         "forward flow from the points near the desired equilibrium"),
        ("focus_forward_from_backward.png", "(no counterpart)",
         "forward check from the end points of the backward flow near the desired equilibrium"),
        ("focus_distance.png", "(no counterpart)",
         "distance d to the antipodal saddle along the forward flow from the focus points"),
        ("focus_distance_desired.png", "Fig. 5f: eq:dmet along the forward flow",
         "distance d to the desired equilibrium, forward from the points"),
    ]  # fmt: skip
    figures = [captioned(out, name, p, c) for name, p, c in spec if (out / name).is_file()]
    un = [t.unstable_component for t in trs]
    findings = [
        Finding(
            "The paper's points from E^s_loc (frozen v1, v5) are not on the stable subspace of the true "
            "linearization: each carries a true-unstable component |x_u|, which is why the forward flow "
            "leaves the saddle after a few ms, as the paper saw. Points from the true stable subspace stay "
            "until the double-precision floor.",
            f"|x_u| of the paper's points {min(un):.2g} to {max(un):.2g}; stays "
            f"{_stay(cmp['paper'], saddle.t_forward)} (paper points) against "
            f"{_stay(cmp['true'], saddle.t_forward)} (true subspace); bound "
            f"ln(1e-3/(eps omega_d))/lambda_u = {1e3 * lim['max_time_near_saddle']:.2f} ms with the true "
            f"lambda_u = {lim['unstable_exponent_true']:.2f} 1/s (frozen {lim['unstable_exponent_frozen']:.2f} 1/s)",
            cmd("manifold", "--json") + "; " + cmd("manifold", "--method", "true", "--json"),
        ),
        Finding(
            f"{eq('eq:elocs')} read literally uses v3 (lambda = 0, xi along e3), which violates the "
            f"constraint {eq('eq:constr')} and makes the varsigma term vanish; pdav uses v4 (lambda = -gamma, "
            "the stable spin mode) by default.",
            "docs/design.md item 4 (the stable eigenspace of eq:elocs); the literal reading is --spin-vector v3",
            cmd("manifold", "--spin-vector", "v3", "--json"),
        ),
    ]
    return Section(
        key="manifold",
        title="VIII. Flow close to the PDAV equilibria (Figs. 3-5)",
        intro=(
            f"{saddle.points} points from {eq('eq:elocs')} (epsilon = varsigma = 1e-6, sigma = 1 + 1i) and "
            f"{focus.points} from {eq('eq:deslocs')} (epsilon = 1e-6, varsigma = 1e-7), flowed backward "
            f"(to t = {saddle.t_max:.4g} s and {focus.t_max:.4g} s) and forward (to {saddle.t_forward:.4g} s "
            f"and {focus.t_forward:.4g} s) with the {saddle.integrator} integrator at h = {_steps(saddle, focus)}"
            f"{_window_words(sc)}; R_d = I, omega_d = {spin:g} e3 rad/s (the section's "
            f"constant reference; the manoeuvre's segments do not enter). d is the distance "
            f"{eq('eq:dmet')}, which adds the dimensionless Psi to |omega - omega_d| in rad/s; |x_u| is the "
            "size of a point's component along the true unstable subspace. Shown by: "
            + cmd("manifold", "--json")
            + "; "
            + cmd("manifold", "--equilibrium", "desired", "--json")
        ),
        summary={"antipodal": saddle.to_dict(), "desired": focus.to_dict()},
        rows=rows,
        figures=figures,
        findings=findings,
        files=["manifold.json", "flows_saddle.nc", "flows_focus.nc"],
        banner=banner(sc, ["flows"]),
    )


STUDIES: dict[str, Study] = {
    "simulate": simulate_study,
    "linearize": linearize_study,
    "frequency": frequency_study,
    "manifold": manifold_study,
    "implementing": implementing_study,
}


def studies_for(sc: Scenario) -> dict[str, Study]:
    """The studies of ``sc``'s report: :data:`STUDIES`, and with ``[implementation]`` (real
    hardware: a sample rate to design for) the gains for this vehicle (issue 24)."""
    out = dict(STUDIES)
    if sc.implementation is not None:
        from pdav.report.design_study import design_study

        out["design"] = design_study
    return out
