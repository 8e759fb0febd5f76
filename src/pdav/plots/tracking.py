"""The paper's Fig. 2 panels for a tracking simulation (matplotlib).

:func:`fig2` returns the four figures (``name -> matplotlib Figure``), each carrying a
one-sentence caption (:func:`pdav.plots.caption`); :func:`fig2_panels` writes them as PNGs
(creating the folder) with the caption embedded.

Why the panels look as they do:

- Fig. 2d: the transverse torques u1, u2 oscillate at the spin frequency (omega_d/(2 pi),
  159 Hz for the paper), far faster than the manoeuvre, so drawn sample by sample they fill
  solid bands. The main panel shows their envelopes (the largest |u_i| over one spin period,
  taken from the per-step maxima, so no peak between samples is missed) beside |u|; a zoom
  over a few spin periods at the peak shows the oscillation itself, and u3 (a thousand times
  smaller) has its own axis.
- Fig. 2c: the Euler 3-1-3 rates are shown only where theta is above
  :data:`pdav.analysis.tracking.metrics.EULER_MIN_THETA_DEG` (eq:omegaeuler divides by sin(theta),
  and the run starts at theta = 0); the excluded start is shaded and said. The spectra mark
  the band around the line being looked for (the paper's 318.6454 Hz FFT line when the
  scenario spins at the paper's 1000 rad/s, else the eq:freqest estimate for the scenario)
  and its noise floor, so whether a line stands out of that floor can be seen.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pdav.analysis.tracking.metrics import EULER_MIN_THETA_DEG, Spectrum, spectra
from pdav.integrate.simulate import SimulationResult
from pdav.plots._common import save_png, set_caption

__all__ = ["fig2", "fig2_panels", "pointing_figure", "errors_figure", "rates_figure", "torque_figure"]

#: the spin (rad/s) at which the paper measured its 318.6454 Hz line
PAPER_SPIN = 1000.0
#: half-width (Hz) of the band searched around the line (as pdav.analysis.linear.frequency.paper_line_report)
BAND_HALFWIDTH_HZ = 5.0


def _sphere(ax) -> None:
    u, v = np.mgrid[0 : 2 * np.pi : 40j, 0 : np.pi : 20j]
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v), color="0.85", linewidth=0.4)


def pointing_figure(res: SimulationResult) -> Figure:
    """Fig. 2a: the pointing axis q(t) on S^2 with q_d, projections and the body axes."""
    fig = Figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    _sphere(ax)
    q = res.q
    ax.plot(q[:, 0], q[:, 1], q[:, 2], color="tab:blue", lw=2, label="q (pointing axis)")
    ax.plot(res.q_d[:, 0], res.q_d[:, 1], res.q_d[:, 2], "k--", lw=1, label="q_d")
    # projections on the coordinate planes (the paper's green curves)
    kw = {"color": "tab:green", "lw": 1}
    ax.plot(q[:, 0], q[:, 1], -1.2 * np.ones_like(q[:, 2]), **kw, label="projections")
    ax.plot(q[:, 0], 1.2 * np.ones_like(q[:, 1]), q[:, 2], **kw)
    ax.plot(-1.2 * np.ones_like(q[:, 0]), q[:, 1], q[:, 2], **kw)
    for r, name in ((res.R[0], "initial"), (res.R[-1], "final")):
        for i, c in enumerate(("tab:red", "tab:orange", "tab:purple")):
            ax.quiver(0, 0, 0, *r[:, i], color=c, lw=1.5 if name == "final" else 0.8,
                      arrow_length_ratio=0.1)  # fmt: skip
    lim = (-1.2, 1.2)
    ax.set(xlim=lim, ylim=lim, zlim=lim, xlabel="E1", ylabel="E2", zlabel="E3")
    ax.set_title(
        "Fig. 2a: pointing manoeuvre\n(body axes e1 red, e2 orange, e3 purple; thin initial, thick final)",
        fontsize=10,
    )
    ax.set_box_aspect((1, 1, 1))
    ax.legend(loc="upper left", fontsize=8)
    ang = math.degrees(math.acos(float(np.clip(q[0] @ q[-1], -1.0, 1.0))))
    return set_caption(
        fig,
        f"The pointing axis q (blue) follows q_d (dashed) over the unit sphere, {ang:.0f} deg from start "
        "to end, with its projections on the coordinate planes in green.",
    )


def errors_figure(res: SimulationResult) -> Figure:
    """Fig. 2b: the percentage pointing error Psi% and the spin error e_omega3."""
    fig = Figure(figsize=(8, 5))
    a, b = fig.subplots(2, 1, sharex=True)
    psi_pct = 100.0 * res.step_max[:, 0] / 2.0  # Psi% = 100 Psi / 2, per-step maxima
    a.plot(res.t, psi_pct, lw=0.8)
    a.set(ylabel="Psi% (%)", title="Fig. 2b: percentage pointing error (top), spin error (bottom)")
    b.plot(res.t, res.e_omega[:, 2], lw=0.8, color="tab:red")
    b.set(xlabel="t (s)", ylabel="e_omega3 (rad/s)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return set_caption(
        fig,
        f"The pointing error stays below {psi_pct.max():.2g} % and the spin error below "
        f"{res.step_max[:, 1].max():.2g} rad/s over the whole manoeuvre (largest values over every step).",
    )


def _line_to_mark(res: SimulationResult, line_hz: float | None) -> tuple[float, str]:
    """The frequency (Hz) whose band Fig. 2c marks, and its legend label."""
    from pdav.analysis.linear.frequency import PAPER_FFT_HZ, nutation_estimate

    if line_hz is not None:
        return float(line_hz), f"line looked for, {line_hz:.4g} Hz"
    spin = float(res.scenario.reference.spin)
    if spin == PAPER_SPIN:
        return PAPER_FFT_HZ, f"paper's FFT line {PAPER_FFT_HZ} Hz"
    est = nutation_estimate(res.scenario).nutation_hz
    return est, f"eq:freqest f_n = {est:.2f} Hz at {spin:g} rad/s"


def rates_figure(
    res: SimulationResult, spec: dict[str, Spectrum] | None = None, *, line_hz: float | None = None
) -> Figure:
    """Fig. 2c: precession and nutation rates (rad/s) and their spectra, with the band of the
    line looked for (``line_hz``, Hz; default see the module docstring) and its floor marked."""
    from pdav.analysis.linear.frequency import paper_line_report

    spec = spectra(res) if spec is None else spec
    hz, hz_label = _line_to_mark(res, line_hz)
    fig = Figure(figsize=(11, 8.2))
    gs = fig.add_gridspec(3, 3, height_ratios=(1.0, 1.0, 1.25))
    rates = res.euler_rates
    a = fig.add_subplot(gs[0, :])
    b = fig.add_subplot(gs[1, :], sharex=a)
    window = None
    for ax, name, col, label in (
        (a, "phi_dot", "k", "phi_dot (rad/s)"),
        (b, "theta_dot", "tab:blue", "theta_dot (rad/s)"),
    ):
        if name in spec:
            t0, t1 = spec[name].window_s
            window = (t0, t1)
            sel = (res.t >= t0) & (res.t <= t1)
            ax.plot(res.t[sel], rates[sel, 0 if name == "phi_dot" else 1], color=col, lw=0.7)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    a.set_title("Fig. 2c: Euler 3-1-3 precession rate phi_dot (top) and nutation rate theta_dot (middle)",
                fontsize=10)  # fmt: skip
    b.set_xlabel("t (s)")
    a.set_xlim(float(res.t[0]), float(res.t[-1]))
    if window is not None and window[0] > res.t[0]:
        for ax in (a, b):
            ax.axvspan(res.t[0], window[0], color="0.85", zorder=0)
        a.text(
            0.5 * (res.t[0] + window[0]), 0.5,
            f"theta < {EULER_MIN_THETA_DEG:g} deg:\nnot shown,\neq:omegaeuler\ndivides by\nsin(theta)",
            transform=a.get_xaxis_transform(), ha="center", va="center", fontsize=7, color="0.3",
        )  # fmt: skip
    report = paper_line_report(
        {k: spec[k] for k in ("phi_dot", "theta_dot") if k in spec}, hz, BAND_HALFWIDTH_HZ
    )
    lo, hi = hz - BAND_HALFWIDTH_HZ, hz + BAND_HALFWIDTH_HZ
    for j, (name, col) in enumerate((("phi_dot", "k"), ("theta_dot", "tab:blue"))):
        ax = fig.add_subplot(gs[2, j])
        if name in spec:
            s = spec[name]
            ax.semilogy(s.freqs, np.maximum(s.amplitude, 1e-16), color=col, lw=0.6)
            shown = s.amplitude[(s.freqs > 0.0) & (s.freqs <= 800.0)]
            ax.set_ylim(bottom=max(float(shown.min()), 1e-16) / 10.0)
            ax.axvspan(
                lo,
                hi,
                color="tab:orange",
                alpha=0.3,
                lw=0,
                label=f"band {hz:.1f} +- {BAND_HALFWIDTH_HZ:g} Hz",
            )
            ax.set_title(f"{name} spectrum (Hann, df = {s.resolution_hz:.3f} Hz)", fontsize=9)
            ax.legend(fontsize=7, loc="upper right")
        ax.set(xlabel="f (Hz)", ylabel=f"amplitude of {name} (rad/s)", xlim=(0, 800))
        ax.grid(alpha=0.3)
    verdict = "no theta_dot spectrum"
    z = fig.add_subplot(gs[2, 2])
    if "theta_dot" in spec:
        s, r = spec["theta_dot"], report["theta_dot"]
        sel = (s.freqs >= hz - 4 * BAND_HALFWIDTH_HZ) & (s.freqs <= hz + 4 * BAND_HALFWIDTH_HZ)
        z.semilogy(
            s.freqs[sel], np.maximum(s.amplitude[sel], 1e-16), color="tab:blue", lw=0.8, marker=".", ms=2
        )
        z.axvspan(lo, hi, color="tab:orange", alpha=0.3, lw=0)
        floor = r["band_floor"]
        z.hlines(
            floor, lo, hi, color="k", ls="--", lw=1.6, zorder=4, label=f"band floor (median) {floor:.2g}"
        )
        z.hlines(
            100 * floor, lo, hi, color="tab:red", ls=":", lw=1.2, label="100 x floor: a line stands above"
        )
        z.axvline(hz, color="tab:red", lw=0.8, alpha=0.6, label=hz_label)
        if r["present"]:
            verdict = f"line at {r['nearest_hz']:.4f} Hz ({r['amplitude']:.2g} rad/s)"
        elif r["nearest_hz"] is not None:
            verdict = f"nearest line {r['nearest_hz']:.2f} Hz, not within one bin of {hz:.4g} Hz"
        else:
            top = r["strongest_in_band"]["amplitude"] if r["strongest_in_band"] else float("nan")
            verdict = f"no line near {hz:.4g} Hz: band max {top:.2g} rad/s, at the floor"
        z.set_title("theta_dot near the band: " + ("LINE PRESENT" if r["present"] else "NO LINE"), fontsize=9)
        z.text(0.03, 0.5, verdict.replace(": ", ":\n", 1), transform=z.transAxes, fontsize=7, va="center",
               bbox={"fc": "white", "ec": "0.7", "alpha": 0.9}, zorder=5)  # fmt: skip
        ymax = max(float(np.max(s.amplitude[sel])), 100 * floor)
        z.set_ylim(float(np.min(s.amplitude[sel])) / 3.0, ymax * 30)
        z.legend(fontsize=6.5, loc="upper left")
    z.set(xlabel="f (Hz)", ylabel="amplitude of theta_dot (rad/s)")
    z.grid(alpha=0.3)
    fig.tight_layout()
    when = (
        f"from t = {window[0]:.3g} s, where theta first exceeds {EULER_MIN_THETA_DEG:g} deg" if window else ""
    )
    return set_caption(
        fig,
        f"Precession and nutation rates follow the two pointing segments ({when}); in the theta_dot "
        f"spectrum the orange band around {hz:.4g} Hz shows {verdict}.",
    )


def _spin_period_samples(res: SimulationResult) -> int:
    spin = abs(float(res.scenario.reference.spin))
    fs = float(res.scenario.integrator.sample_rate)
    return max(1, round(fs * 2.0 * math.pi / spin)) if spin > 0.0 else 1


def torque_figure(res: SimulationResult) -> Figure:
    """Fig. 2d: envelopes of u1, u2 and |u| (N m), a zoom on the spin-rate oscillation, and u3."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    n = _spin_period_samples(res)
    # per-step maxima of |u_i| and |u| over each sample interval, then the largest over one spin
    # period: the upper envelope, with no peak between samples missed
    # (row k of step_max covers the steps from sample k-1 on, so the samples join in for the last one)
    sampled = np.column_stack([np.abs(res.u), np.linalg.norm(res.u, axis=1)])
    env = maximum_filter1d(np.maximum(res.step_max[:, 2:6], sampled), size=n, axis=0, mode="nearest")
    # the smallest sampled value over one spin period: the lower edge of the range
    low = minimum_filter1d(np.column_stack([res.u[:, 2], np.linalg.norm(res.u, axis=1)]), size=n, axis=0,
                           mode="nearest")  # fmt: skip
    high3 = maximum_filter1d(res.u[:, 2], size=n, mode="nearest")
    unorm = res.step_max[:, 5]
    t = res.t
    fig = Figure(figsize=(11, 6.4))
    gs = fig.add_gridspec(2, 3, height_ratios=(1.6, 1.0))
    ax = fig.add_subplot(gs[0, :2])
    zoom = fig.add_subplot(gs[0, 2])
    a3 = fig.add_subplot(gs[1, :])
    cols = ("tab:red", "tab:green", "tab:blue")
    ax.fill_between(t, low[:, 1], env[:, 3], color="0.8", lw=0, label="range of |u| within a spin period")
    ax.plot(t, env[:, 3], color="k", lw=1.2, label="envelope of |u|")
    for i in range(2):
        ax.plot(t, env[:, i], color=cols[i], lw=1.2, label=f"envelope of |u{i + 1}|")
    spin = float(res.scenario.reference.spin)
    f_spin = abs(spin) / (2.0 * math.pi)
    ax.set(xlabel="t (s)", ylabel="torque (N m)")
    ax.set_title(
        f"Fig. 2d: control torque (body axes); u1, u2 oscillate at |omega_d|/(2 pi) = {f_spin:.1f} Hz",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    # the zoom: four spin periods centred on the largest |u|
    k = int(np.argmax(unorm))
    half = 2 * n
    sl = slice(max(0, k - half), min(len(t), k + half + 1))
    ax.axvspan(t[sl][0], t[sl][-1], color="tab:purple", alpha=0.6, lw=0, label="zoomed on the right")
    ax.legend(fontsize=8, loc="upper right")
    tz = 1e3 * (t[sl] - t[k])
    for i in range(2):
        zoom.plot(tz, res.u[sl, i], color=cols[i], lw=1.0, label=f"u{i + 1}")
        zoom.plot(tz, env[sl, i], color=cols[i], lw=0.8, ls="--")
        zoom.plot(tz, -env[sl, i], color=cols[i], lw=0.8, ls="--")
    zoom.plot(tz, np.linalg.norm(res.u[sl], axis=1), color="k", lw=1.0, label="|u|")
    m = float(env[sl, 3].max())
    zoom.set_ylim(-1.1 * m, 1.55 * m)
    zoom.set(xlabel=f"t - {t[k]:.3f} s (ms)", ylabel="torque (N m)")
    zoom.set_title(f"zoom: 4 spin periods ({4e3 * n / res.scenario.integrator.sample_rate:.1f} ms); "
                   "dashed: +- envelopes", fontsize=8)  # fmt: skip
    zoom.legend(fontsize=7, loc="upper center", ncol=3)
    zoom.grid(alpha=0.3)
    a3.fill_between(
        t, low[:, 0], high3, color="lightsteelblue", lw=0, label="range of u3 within a spin period"
    )
    a3.plot(t, env[:, 2], color="navy", lw=0.9, label="envelope of |u3|")
    a3.set(xlabel="t (s)", ylabel="u3 (N m)")
    a3.set_title("spin-axis torque u3 on its own scale", fontsize=9)
    a3.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    a3.legend(fontsize=8, loc="upper right")
    a3.grid(alpha=0.3)
    fig.tight_layout()
    peaks = res.step_max[:, 2:5].max(axis=0)
    return set_caption(
        fig,
        f"The torque peaks at |u| = {unorm.max():.3g} N m at t = {t[k]:.2f} s; u1 and u2 swing at the "
        f"spin frequency {f_spin:.1f} Hz inside their envelopes (peaks {peaks[0]:.3g} and {peaks[1]:.3g} "
        f"N m, zoom on the right), while u3 stays below {peaks[2]:.2g} N m.",
    )


def fig2(
    res: SimulationResult, spec: dict[str, Spectrum] | None = None, *, line_hz: float | None = None
) -> dict[str, Figure]:
    """The four Fig. 2 panels as matplotlib figures, ``name -> Figure`` (names as the PNG files
    without ``.png``); each carries its caption (:func:`pdav.plots.caption`).

    ``spec``: spectra from :func:`pdav.analysis.tracking.metrics.spectra` (computed when omitted);
    ``line_hz``: the line (Hz) whose band Fig. 2c marks (see the module docstring).
    """
    spec = spectra(res) if spec is None else spec
    return {
        "fig2a_pointing": pointing_figure(res),
        "fig2b_errors": errors_figure(res),
        "fig2c_rates": rates_figure(res, spec, line_hz=line_hz),
        "fig2d_torque": torque_figure(res),
    }


def fig2_panels(
    res: SimulationResult,
    spec: dict[str, Spectrum] | None,
    out: str | Path,
    *,
    line_hz: float | None = None,
) -> list[Path]:
    """Write the four Fig. 2 panels as PNGs into the folder ``out`` (created if missing), captions
    embedded; returns their paths (a, b, c, d)."""
    out = Path(out)
    return [
        save_png(f, out / f"{name}.png", bbox_inches="tight")
        for name, f in fig2(res, spec, line_hz=line_hz).items()
    ]
