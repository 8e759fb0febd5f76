"""The studies of ``pdav reproduce``, one function per paper section.

Each study takes the scenario and a folder to write into, and returns a :class:`Section`:
its ``--json`` summary, a "paper | pdav | difference" table, its figures beside the
paper's captions, and a plain statement wherever pdav finds something other than the paper.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from pdav.io.output import dumps_json
from pdav.model.params import Scenario
from pdav.report.model import Figure, Finding, Row, Section, difference

__all__ = ["simulate_study", "STUDIES"]


def _bound_row(quantity: str, paper_text: str, bound: float, value: float, unit: str) -> Row:
    ok = value < bound
    return Row(
        quantity,
        paper_text,
        f"{value:.4g} {unit}",
        difference(bound, value),
        "within the paper's bound" if ok else "ABOVE the paper's bound",
    )


def simulate_study(sc: Scenario, out: Path) -> Section:
    """Sec. IV, Fig. 2: the tracking case with the literal and the consistent reference."""
    from pdav.analysis.metrics import spectra, tracking_summary
    from pdav.integrate.simulate import simulate
    from pdav.io.dataset import simulation_dataset
    from pdav.io.output import write_netcdf
    from pdav.plots.tracking import fig2_panels

    res = simulate(sc)
    spec = spectra(res)
    summary = tracking_summary(res, spec)
    write_netcdf(simulation_dataset(res), out / "simulation.nc")
    (out / "simulate.json").write_text(dumps_json(summary))
    paths = fig2_panels(res, spec, out)
    cons_sc = dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, kind="consistent"))
    cons = tracking_summary(simulate(cons_sc))
    summary_all = {
        **summary,
        "consistent_reference": {
            k: cons[k] for k in ("max_pointing_error_percent", "max_spin_error", "max_torque")
        },
    }
    rows = [
        _bound_row(
            "max pointing error Psi%", "below 8e-5 %", 8e-5, summary["max_pointing_error_percent"], "%"
        ),
        _bound_row("max spin error e_omega3", "below 6e-3 rad/s", 6e-3, summary["max_spin_error"], "rad/s"),
        Row(
            "max control torque |u|",
            "up to about 0.2 N m",
            f"{summary['max_torque']:.4g} N m",
            difference(0.2, summary["max_torque"]),
            "components " + ", ".join(f"{c:.3g}" for c in summary["max_torque_components"]),
        ),
        Row("SO(3) drift max |R^T R - I|", "not reported", f"{summary['orthogonality_error']:.2g}"),
        Row(
            "max Psi% with the consistent reference",
            "not reported",
            f"{cons['max_pointing_error_percent']:.3g} %",
            "",
            "DESIGN item 3",
        ),
    ]
    captions = [
        ("Fig. 2a: attitude manoeuvre with projections (green)", "pointing path q(t) on S^2, q_d dashed"),
        ("Fig. 2b: top, percentage pointing error; bottom, propeller spin error", "Psi% and e_omega3"),
        (
            "Fig. 2c: precession rate (top), nutation rate (middle), their FFTs (bottom)",
            "Euler 3-1-3 rates by eq:omegaeuler and Hann amplitude spectra",
        ),
        ("Fig. 2d: control effort", "u1, u2, u3 and |u| in body axes"),
    ]
    figures = [Figure(p.name, a, b) for p, (a, b) in zip(paths, captions, strict=True)]
    findings = [
        Finding(
            "With the paper's literal reference (R_d without spin, omega_d = spin e3) the sliding "
            "variable s is driven by R_d's rotation; with a dynamically consistent reference "
            "ds/dt = -gamma s holds exactly and the pointing error falls to the numerical floor.",
            f"max Psi% {summary['max_pointing_error_percent']:.3g} % (literal) against "
            f"{cons['max_pointing_error_percent']:.3g} % (consistent); the decay test "
            "tests/test_closed_loop.py::test_sliding_variable_decays_exactly_with_a_consistent_reference",
            "pdav simulate --json --reference consistent",
        )
    ]
    return Section(
        key="simulate",
        title="IV. A PDAV tracking case (Fig. 2)",
        intro=(
            "90 deg about E1 then 90 deg about E3, minimum-snap segments of 2 s each and a 0.5 s hold, "
            f"spin 1000 rad/s, RKMK4 at h = {res.step:g} s ({res.steps} steps, "
            f"{res.wall_time:.2f} s of integration). Maxima are taken over every step."
        ),
        summary=summary_all,
        rows=rows,
        figures=figures,
        findings=findings,
        files=["simulation.nc", "simulate.json"],
    )


def _spectrum_figures(spec: dict, out: Path, est_hz: float, paper_hz: float) -> list[Figure]:
    """Spectra near the nutation band: PNG and an interactive plotly figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import plotly.graph_objects as go

    names = [n for n in ("theta_dot", "theta_dot_psi_reversed", "omega1", "u3") if n in spec]
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.2 * len(names)), sharex=True)
    pfig = go.Figure()
    for ax, n in zip(np.atleast_1d(axes), names, strict=True):
        sp = spec[n]
        ax.semilogy(sp.freqs, np.maximum(sp.amplitude, 1e-16), lw=0.7)
        ax.axvline(paper_hz, color="tab:red", ls="--", lw=0.8, label=f"paper FFT {paper_hz} Hz")
        ax.axvline(est_hz, color="tab:green", ls=":", lw=0.8, label=f"eq:freqest {est_hz:.2f} Hz")
        ax.set(ylabel=n, xlim=(140, 340))
        ax.set_title(f"{n}: {sp.description} (df = {sp.resolution_hz:.3f} Hz)", fontsize=8)
        pfig.add_trace(go.Scatter(x=sp.freqs, y=np.maximum(sp.amplitude, 1e-16), name=n, mode="lines"))
    np.atleast_1d(axes)[0].legend(fontsize=7)
    np.atleast_1d(axes)[-1].set_xlabel("f (Hz)")
    fig.tight_layout()
    fig.savefig(out / "spectra_lines.png", dpi=110)
    plt.close(fig)
    pfig.add_vline(x=paper_hz, line_dash="dash", line_color="red")
    pfig.add_vline(x=est_hz, line_dash="dot", line_color="green")
    pfig.update_layout(
        title="Amplitude spectra (Hann), zoom into the lines; red: paper's 318.6454 Hz, green: eq:freqest",
        xaxis={"title": "f (Hz)", "range": [150, 330]},
        yaxis={"title": "amplitude", "type": "log"},
    )
    (out / "spectra_lines.plotly.json").write_text(pfig.to_json())
    return [
        Figure(
            "spectra_lines.png",
            "Fig. 2c bottom: precession and nutation frequency by FFT (318.6454 Hz)",
            "spectra of theta_dot as printed, theta_dot with psi reversed, omega1 and u3",
        ),
        Figure("spectra_lines.plotly.json", "(no counterpart)", "the same spectra, interactive"),
    ]


def frequency_study(sc: Scenario, out: Path) -> Section:
    """Sec. VI: the nutation estimate eq:freqest against every measured line."""
    from pdav.analysis.frequency import PAPER_ESTIMATE_HZ, PAPER_FFT_HZ, measure
    from pdav.cli.frequency import frequency_report
    from pdav.integrate.simulate import simulate

    res = simulate(sc)
    rep = frequency_report(sc, res=res)
    (out / "frequency.json").write_text(dumps_json(rep))
    spec = measure(res)
    est = rep["estimate_hz"]["nutation"]
    figures = _spectrum_figures(spec, out, est, PAPER_FFT_HZ)
    line = rep["paper_fft_line"]["by_signal"]

    def at_paper_line(name: str) -> str:
        e = line.get(name)
        if not e:
            return "not measured"
        if e["present"]:
            return f"line at {e['nearest_hz']:.4f} Hz (amplitude {e['amplitude']:.3g})"
        return f"absent: band floor {e['band_floor']:.2g}, strongest line elsewhere {e['strongest_line']:.2g}"

    lam = rep["estimate"]["lambda_1"]
    lam = complex(lam[0], lam[1]) if isinstance(lam, list) else complex(lam)
    rows = [
        Row(
            "mu_1 = Im lambda_1 (desired, frozen)",
            "1.0055e3 rad/s",
            f"{lam.imag:.4f} rad/s",
            difference(1005.5, lam.imag),
        ),
        Row(
            "f_n = (omega_d + mu_1)/(2 pi), eq:freqest",
            f"{PAPER_ESTIMATE_HZ} Hz",
            f"{est:.4f} Hz",
            difference(PAPER_ESTIMATE_HZ, est),
            "the paper truncates 319.185",
        ),
        Row(
            "FFT line in theta_dot (eq:omegaeuler as printed)",
            f"{PAPER_FFT_HZ} Hz",
            at_paper_line("theta_dot"),
            "",
            "resolution 0.248 Hz",
        ),
        Row(
            "the same, theta_dot with psi's sign reversed",
            f"{PAPER_FFT_HZ} Hz",
            at_paper_line("theta_dot_psi_reversed"),
            "",
            "a doublet around 2 omega_d/(2 pi)",
        ),
        Row("u3 (spin torque)", "not reported", at_paper_line("u3")),
        Row(
            "peak torque |u|",
            "up to about 0.2 N m",
            f"{rep['actuator']['peak_torque']:.4g} N m",
            difference(0.2, rep["actuator"]["peak_torque"]),
            f"analytic prediction {rep['actuator']['predicted_peak_torque']:.4g} N m",
        ),
    ]
    for name in ("omega1", "u1", "u2", "u3"):
        pk = rep["measured"][name]["peaks"][:2]
        rows.append(
            Row(f"strongest lines of {name}", "not reported", ", ".join(f"{p['hz']:.3f} Hz" for p in pk))
        )
    d = rep["derivation_vs_expm"]
    findings = [
        Finding(
            "The paper's 318.6454 Hz line does not appear in theta_dot computed with eq:omegaeuler as "
            "printed (Euler 3-1-3, R = Rz(phi) Rx(theta) Rz(psi)) and a perfect controller model. It "
            "appears, as the upper line of a doublet around 2 omega_d/(2 pi) = 318.31 Hz, in theta_dot "
            "with psi's sign reversed, and in theta_dot as printed whenever the controller's model "
            "differs from the plant. The estimate 319.19 Hz is not that doublet's centre.",
            f"theta_dot as printed: {at_paper_line('theta_dot')}; psi reversed: "
            f"{at_paper_line('theta_dot_psi_reversed')}",
            "pdav frequency --json",
        ),
        Finding(
            "eq:solreexp as printed omits the decay exp(pi_k t), and the product-to-sum step swaps the "
            "sign of D2; corrected, every step of the derivation matches expm(A t) x0 to ~3e-11, and "
            "the omega_d - mu_1 tone vanishes because v1 is circular.",
            f"relative error against expm: eq:solreexp as printed {d['eq:solreexp_as_printed']:.2g}, "
            f"corrected {d['eq:solreexp']:.2g}; two tones as printed {d['two_tone_as_printed']:.2g}, "
            f"corrected {d['two_tone_corrected']:.2g}",
            "pdav frequency --json  (key derivation_vs_expm)",
        ),
    ]
    return Section(
        key="frequency",
        title="VI. Precession/nutation frequency estimation",
        intro=(
            "The paper's estimate from the frozen linearization at the desired equilibrium, the "
            "derivation rebuilt as code and checked against expm(A t), and the measured lines of every "
            f"signal of the tracking case ({rep['euler_convention']})."
        ),
        summary=rep,
        rows=rows,
        figures=figures,
        findings=findings,
        files=["frequency.json"],
    )


#: the paper's printed frozen eigenvalues (Sec. des and Sec. anti), units 1/s
PAPER_EIGENVALUES = {
    "desired": [complex(-14.1, 1005.5), complex(-2569.3, 5.5), 0.0, -500.0],
    "antipodal": [complex(-783.6, 751.3), complex(2367.0, 248.7), 0.0, -500.0],
}


def _z(p) -> complex:
    return complex(p[0], p[1])


def _fmt_z(z: complex) -> str:
    if abs(z.imag) < 1e-6 * max(1.0, abs(z)):
        return f"{z.real:.4f}"
    return f"{z.real:.4f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.4f}i"


def linearize_study(sc: Scenario, out: Path) -> Section:
    """Secs. V-VII: eq:mat at both equilibria, frozen (paper) against the true exponents."""
    import numpy as np

    from pdav.analysis.stability import critical_spins, stability_sweep, sweep_figure, sweep_table
    from pdav.cli.linearize import linearize_report

    reps = {w: linearize_report(sc, w, None) for w in ("desired", "antipodal")}
    rows: list[Row] = []
    for which, rep in reps.items():
        frozen = [_z(p) for p in rep["frozen"]["eigenvalues"]]
        for k, paper in enumerate(PAPER_EIGENVALUES[which]):
            z = frozen[k]
            diff = f"{abs(z - paper):.3g}" + (
                " (within the printed rounding)" if abs(z - paper) <= 0.05 else ""
            )
            rows.append(
                Row(
                    f"{which}: lambda_{k + 1} (frozen eq:mat)",
                    _fmt_z(complex(paper)),
                    _fmt_z(z),
                    diff,
                    "lambda_5,6 are the conjugates of lambda_1,2",
                )
            )
        rows.append(
            Row(
                f"{which}: classification",
                "stable focus" if which == "desired" else "saddle",
                f"frozen: {rep['frozen']['classification']}; true: {rep['classification']}",
            )
        )
        true = sorted((_z(p) for p in rep["body"]["eigenvalues"]), key=lambda z: z.real)
        rows.append(
            Row(
                f"{which}: true exponents (body frame, = Floquet)",
                "not computed",
                ", ".join(_fmt_z(z) for z in true),
                f"Floquet vs body {rep['floquet']['multiplier_vs_body_rel_error']:.1g}",
            )
        )
        rows.append(
            Row(
                f"{which}: printed A against autodiff",
                "(A derived by hand)",
                f"max abs {rep['jacobian_check']['max_abs_error']:.2g}",
            )
        )
    (out / "linearize.json").write_text(dumps_json(reps))
    spins = np.linspace(200.0, 2000.0, 10)
    ds = stability_sweep(sc, spins)
    sweep_figure(ds, out / "stability_sweep.png")
    from pdav.io.output import write_netcdf

    write_netcdf(ds, out / "stability_sweep.nc")
    crit = critical_spins(ds)
    false_spins = [
        float(w)
        for w in ds["omega_d"].values[ds["frozen_false_instability"].sel(equilibrium="desired").values]
    ]
    g = sc.gains
    threshold = float(np.sqrt(g.gamma * g.Lambda / g.eta))
    findings = [
        Finding(
            "The body spins at the equilibria, so they are relative equilibria and A(t) is periodic; the "
            "eigenvalues of eq:mat frozen at one instant are not the characteristic exponents. The true "
            "exponents (Floquet multipliers of the nonlinear flow over one spin period, and the "
            "time-invariant linearization in body coordinates, which agree) are 0, -gamma (x3) and "
            "-Lambda/eta (x2) at the desired equilibrium, a stable node for every spin, and 0, -gamma (x3), "
            "+(Lambda + 2)/eta (x2) at the antipodal one, a saddle.",
            "desired true: "
            + ", ".join(_fmt_z(_z(p)) for p in reps["desired"]["body"]["eigenvalues"])
            + "; antipodal true: "
            + ", ".join(_fmt_z(_z(p)) for p in reps["antipodal"]["body"]["eigenvalues"])
            + f"; Floquet multipliers agree with exp(lambda T) to "
            f"{reps['desired']['floquet']['multiplier_vs_body_rel_error']:.1g}",
            "pdav linearize --json; pdav linearize --equilibrium antipodal --json",
        ),
        Finding(
            f"The frozen analysis calls the desired equilibrium unstable for |omega_d| > sqrt(gamma Lambda/eta)"
            f" = {threshold:.4f} rad/s ({100 * (threshold / abs(sc.reference.spin) - 1):+.1f} % from this "
            "scenario's spin: near that threshold the frozen Re lambda_1 is small); the nonlinear flow decays "
            "at -gamma at every spin.",
            f"frozen critical spin {', '.join(f'{c:.4f}' for c in crit)} rad/s; frozen-unstable but "
            f"nonlinearly stable at omega_d = {false_spins}",
            "pdav stability-sweep --omega-d 200:2000:10 --json",
        ),
    ]
    figures = [
        Figure(
            "stability_sweep.png",
            "(no counterpart: the paper analyses omega_d = 1000 rad/s only)",
            "frozen eq:mat against true exponents and the nonlinear decay rate over the spin",
        )
    ]
    summary = {
        "desired": reps["desired"],
        "antipodal": reps["antipodal"],
        "stability_sweep": {
            "omega_d": spins,
            "frozen_critical_spins": crit,
            "frozen_false_instability_spins": false_spins,
            "rows": sweep_table(ds),
        },
    }
    return Section(
        key="linearize",
        title="V-VII. Linearization and eigen-structure of both equilibria",
        intro=(
            "eq:mat evaluated at the desired (eq:des) and antipodal (eq:anti) equilibria with the gains "
            "eq:gains; eigenvectors unit-norm with the paper's phase; the printed A checked against "
            "automatic differentiation of eq:cld; then the true exponents of the spinning equilibria."
        ),
        summary=summary,
        rows=rows,
        figures=figures,
        findings=findings,
        files=["linearize.json", "stability_sweep.nc"],
    )


def _median(xs) -> float:
    import numpy as np

    a = np.asarray([x for x in xs if x is not None], dtype=float)
    return float(np.median(a)) if a.size else float("nan")


def manifold_study(sc: Scenario, out: Path) -> Section:
    """Sec. VIII: flows near the saddle's stable manifold and into the desired focus."""
    from pdav.analysis import manifold as mf
    from pdav.cli.manifold import manifold_figures
    from pdav.io.output import write_netcdf
    from pdav.plots.sphere import sphere_figure

    st_paper = mf.study(sc, "antipodal", "paper")
    st_true = mf.study(sc, "antipodal", "true")
    st_focus = mf.study(sc, "desired")
    saddle = mf.summarize(st_paper, st_true, mf.observations(st_paper))
    focus = mf.summarize(st_focus, None, mf.observations(st_focus))
    from pdav.cli.manifold import flows_dataset

    write_netcdf(flows_dataset(st_paper), out / "flows_saddle.nc")
    write_netcdf(flows_dataset(st_focus), out / "flows_focus.nc")
    manifold_figures(st_paper, out)
    manifold_figures(st_focus, out)
    for f in out.glob("*.html"):  # the report embeds plotly JSON instead of 4 MB pages each
        f.unlink()
    b, fb = st_paper.backward, st_focus.backward
    (out / "saddle_backward.plotly.json").write_text(
        sphere_figure(
            b.q, b.spin, title="backward flow from eq:elocs (paper points, v4), coloured by spin"
        ).to_json()
    )
    (out / "focus_backward.plotly.json").write_text(
        sphere_figure(fb.q, fb.spin, title="backward flow from eq:deslocs, coloured by spin").to_json()
    )
    (out / "manifold.json").write_text(dumps_json({"antipodal": saddle, "desired": focus}))
    so, fo = saddle["observations"], focus["observations"]
    cmp = saddle["comparison"]
    lim = saddle["precision_limit"]
    pitch = _median(so["backward_spiral_pitch"])
    rows = [
        Row(
            "saddle, backward: log-spiral pitch near the saddle",
            "approximately logarithmic spirals",
            f"{pitch:.4f}",
            "",
            f"true prediction gamma/omega_d = {so['predicted_pitch_true'][0]:.4g}; "
            f"frozen {so['predicted_pitch_frozen'][0]:.4g}",
        ),
        Row(
            "saddle, backward: turns about the pole by 0.045 s",
            "wrap around S^2 in an intricate manner",
            f"{min(so['backward_azimuth_turns']):.3g} to {max(so['backward_azimuth_turns']):.3g} turns",
            "",
            f"equator crossings per path: {so['backward_equator_crossings']}",
        ),
        Row(
            "saddle: spin at the forward flows' closest approach",
            "converges to -omega_d = -1000 rad/s",
            f"{min(so['forward_from_sample_spin_at_min']):.2f} to {max(so['forward_from_sample_spin_at_min']):.2f}"
            " rad/s",
        ),
        Row(
            "saddle, forward from the paper's points: closest approach (eq:dmet)",
            "very close to the saddle",
            f"median {cmp['paper']['median_min_distance']:.3g}",
            "",
            f"they leave (d > 1e-3) after a median {1e3 * cmp['paper']['median_time_leaving']:.2f} ms",
        ),
        Row(
            "saddle, forward: final distance to the desired equilibrium",
            "converges to the desired",
            f"max {max(t['forward_from_sample']['final_distance_to_desired'] for t in saddle['trajectories']):.2g}",
        ),
        Row(
            "pdav's true-subspace points: closest approach / stay",
            "(not in the paper)",
            f"median {cmp['true']['median_min_distance']:.3g} / {1e3 * cmp['true']['median_time_leaving']:.2f} ms",
            "",
            f"double-precision bound on the stay {1e3 * lim['max_time_near_saddle']:.2f} ms",
        ),
        Row(
            "focus, backward: first equator crossing",
            "between Fig. 5b (t = 0.0068) and 5c (t = 0.0083)",
            f"t = {abs(_median(fo['backward_first_equator_time'])):.4f} s",
        ),
        Row(
            "focus, backward: spin at t = 0.025 s",
            "changes sign past the equator, then begins to increase",
            f"{min(fo['backward_spin_at_t_max']):.1f} to {max(fo['backward_spin_at_t_max']):.1f} rad/s",
            "",
            f"spin range along the flows {fo['backward_spin_range'][0]:.1f} to "
            f"{fo['backward_spin_range'][1]:.1f} rad/s",
        ),
    ]
    figures = [
        Figure(
            "saddle_backward.png",
            "Fig. 3a-f: backward flow from eq:elocs at t = 0.0366, 0.0409, 0.0420, "
            "0.0433, 0.0450 (both sides), colour = spin",
            "backward flow phi^-t of the ten paper points (v4), "
            "snapshots and both sides of S^2; hidden paths faded",
        ),
        Figure(
            "saddle_backward.plotly.json",
            "Fig. 3 (interactive counterpart)",
            "rotate to look behind the sphere",
        ),
        Figure(
            "saddle_forward_from_sample.png",
            "Fig. 4a: forward flow from the points p_s on S^2",
            "forward flow phi^t from the sampled points",
        ),
        Figure(
            "saddle_distance.png",
            "Fig. 4b: eq:dmet to the saddle along the forward flow",
            "distance to (-q_d, -omega_d); threshold 1e-3 marks leaving",
        ),
        Figure(
            "saddle_forward_from_backward.png",
            "(Sec. fcse: the forward check of backward-computed points)",
            "forward flow from phi^-t_max of the points: the unstable direction amplifies rounding by "
            "exp(2083 t_max), so it cannot return to the saddle at t_max = 0.045 s",
        ),
        Figure(
            "focus_backward.png",
            "Fig. 5a-e: backward flow from eq:deslocs at t = 0.0058, 0.0068, 0.0083, "
            "0.0250 and detail near -q_d",
            "backward flow of the ten points near the focus",
        ),
        Figure(
            "focus_backward.plotly.json",
            "Fig. 5 (interactive counterpart)",
            "rotate to look behind the sphere",
        ),
        Figure(
            "focus_distance_desired.png",
            "Fig. 5f: eq:dmet along the forward flow",
            "distance to the desired equilibrium, forward from the points",
        ),
    ]
    findings = [
        Finding(
            "The paper's points from E^s_loc (frozen v1, v5) are not on the stable subspace of the true "
            "linearization: each carries a true-unstable component, which is why the forward flow leaves the "
            "saddle after a few ms, as the paper saw. Points from the true stable subspace stay until the "
            "double-precision floor.",
            f"unstable component of the paper's points {min(t['unstable_component'] for t in saddle['trajectories']):.2g}"
            f" to {max(t['unstable_component'] for t in saddle['trajectories']):.2g}; stays "
            f"{1e3 * cmp['paper']['median_time_leaving']:.2f} ms (paper points) against "
            f"{1e3 * cmp['true']['median_time_leaving']:.2f} ms (true subspace); bound "
            f"ln(1e-3/(eps omega_d))/lambda_u = {1e3 * lim['max_time_near_saddle']:.2f} ms with the true "
            f"lambda_u = {lim['unstable_exponent_true']:.2f} (frozen {lim['unstable_exponent_frozen']:.2f})",
            "pdav manifold --json; pdav manifold --method true --json",
        ),
        Finding(
            "eq:elocs read literally uses v3 (lambda = 0, xi along e3), which violates the constraint eq:constr "
            "and makes the varsigma term vanish; pdav uses v4 (lambda = -500, the stable spin mode) by default.",
            "DESIGN item 4; the literal reading is --spin-vector v3",
            "pdav manifold --spin-vector v3 --json",
        ),
    ]
    return Section(
        key="manifold",
        title="VIII. Flow close to the PDAV equilibria (Figs. 3-5)",
        intro=(
            "Ten points from eq:elocs (epsilon = varsigma = 1e-6, sigma = 1 + 1i) and from eq:deslocs "
            "(epsilon = 1e-6, varsigma = 1e-7), flowed backward and forward with the forced Lie group "
            f"variational integrator at h = {saddle['step']:g} s; R_d = I, omega_d = 1000 e3."
        ),
        summary={"antipodal": saddle, "desired": focus},
        rows=rows,
        figures=figures,
        findings=findings,
        files=["manifold.json", "flows_saddle.nc", "flows_focus.nc"],
    )


STUDIES = {
    "simulate": simulate_study,
    "linearize": linearize_study,
    "frequency": frequency_study,
    "manifold": manifold_study,
}
