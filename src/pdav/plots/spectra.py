"""Spectra near the nutation band (the report's ``spectra_lines`` figure).

One panel per signal, zoomed on the band that holds the paper's FFT line and the eq:freqest
estimate; each panel says in its title whether a line stands out of the band's floor at the
marked line (the test of :func:`pdav.analysis.linear.frequency.paper_line_report`: a local maximum
100 times above the band's median, within one bin), and its y axis carries the signal's unit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pdav.analysis.linear.frequency import paper_line_report
from pdav.analysis.tracking.metrics import Spectrum
from pdav.plots._common import save_png, set_caption

__all__ = ["SHORT_TITLES", "signal_unit", "spectra_lines_figure", "spectra_lines_png", "DEFAULT_SIGNALS"]

DEFAULT_SIGNALS = ("theta_dot", "theta_dot_psi_reversed", "omega1", "u3")
#: short panel titles by signal name (others fall back to the spectrum's description or name)
SHORT_TITLES = {
    "theta_dot": "theta_dot, eq:omegaeuler as printed",
    "theta_dot_psi_reversed": "theta_dot with psi's sign reversed",
    "theta_dot_highpass": "theta_dot, high-passed",
    "phi_dot": "phi_dot, eq:omegaeuler as printed",
    "phi_dot_highpass": "phi_dot, high-passed",
    "omega1": "body rate omega_1",
    "omega2": "body rate omega_2",
    "omega3": "body rate omega_3 (spin)",
    "u1": "control torque u_1",
    "u2": "control torque u_2",
    "u3": "control torque u_3 (spin axis)",
}


def signal_unit(name: str) -> str:
    """The unit of a measured signal: torques in N m, rates in rad/s."""
    return "N m" if name.startswith("u") else "rad/s"


def spectra_lines_figure(
    spec: Mapping[str, Spectrum],
    est_hz: float,
    paper_hz: float | None = None,
    *,
    names: Sequence[str] = DEFAULT_SIGNALS,
    band: tuple[float, float] | None = None,
    halfwidth_hz: float = 5.0,
) -> Figure:
    """Amplitude spectra of ``names`` (those present in ``spec``) near the nutation band.

    ``est_hz``: the eq:freqest estimate (Hz, green dotted); ``paper_hz``: the line looked for
    (Hz, red dashed; the paper's 318.6454 Hz for the paper's spin, ``None`` to look at
    ``est_hz``); ``band``: the frequency range shown (default 60 Hz either side of the marks);
    ``halfwidth_hz``: the half-width of the band searched for the line (shaded).
    """
    names = [n for n in names if n in spec]
    look = float(est_hz if paper_hz is None else paper_hz)
    lo_show, hi_show = band if band is not None else (min(look, est_hz) - 60.0, max(look, est_hz) + 60.0)
    report = paper_line_report({n: spec[n] for n in names}, look, halfwidth_hz)
    fig = Figure(figsize=(8.5, 2.3 * max(len(names), 1) + 0.6))
    axes = np.atleast_1d(fig.subplots(max(len(names), 1), 1, sharex=True))
    verdicts = []
    for ax, n in zip(axes, names, strict=False):
        sp, r = spec[n], report[n]
        sel = (sp.freqs >= lo_show) & (sp.freqs <= hi_show)
        ax.semilogy(sp.freqs[sel], np.maximum(sp.amplitude[sel], 1e-16), lw=0.7, color="tab:blue")
        ax.axvspan(look - halfwidth_hz, look + halfwidth_hz, color="tab:orange", alpha=0.25, lw=0)
        ax.hlines(
            r["band_floor"], look - halfwidth_hz, look + halfwidth_hz, color="k", ls="--", lw=1.2, zorder=4
        )
        if paper_hz is not None:
            ax.axvline(paper_hz, color="tab:red", ls="--", lw=0.8)
        ax.axvline(est_hz, color="tab:green", ls=":", lw=1.0)
        found = f"line at {r['nearest_hz']:.3f} Hz" if r["present"] else f"no line at {look:.4g} Hz"
        verdicts.append(f"{n}: {found}")
        ax.set_title(f"{SHORT_TITLES.get(n, getattr(sp, 'description', '') or n)}: {found}", fontsize=9)
        ax.set_ylabel(f"amplitude\n({signal_unit(n)})", fontsize=8)
        ax.grid(alpha=0.3, which="both")
    if names:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles = [Patch(color="tab:orange", alpha=0.25, label=f"searched band +-{halfwidth_hz:g} Hz"),
                   Line2D([], [], color="k", ls="--", label="band floor (median)")]  # fmt: skip
        if paper_hz is not None:
            handles.append(
                Line2D([], [], color="tab:red", ls="--", label=f"paper's FFT line {paper_hz:g} Hz")
            )
        handles.append(Line2D([], [], color="tab:green", ls=":", label=f"eq:freqest {est_hz:.2f} Hz"))
        axes[0].legend(handles=handles, fontsize=7, loc="upper right", ncol=2)
        res = getattr(spec[names[0]], "resolution_hz", float("nan"))
        fig.suptitle(f"Hann amplitude spectra near the nutation band (bin width {res:.3f} Hz)", fontsize=10)
    axes[-1].set_xlabel("f (Hz)")
    axes[-1].set_xlim(lo_show, hi_show)
    fig.tight_layout()
    return set_caption(
        fig,
        f"Around {look:.4g} Hz (orange band; the floor dashed) "
        + "; ".join(verdicts)
        + f"; the eq:freqest estimate {est_hz:.2f} Hz is dotted.",
    )


def spectra_lines_png(
    spec: Mapping[str, Spectrum],
    path: str | Path,
    est_hz: float,
    paper_hz: float | None = None,
    **kwargs,
) -> Path:
    """Write :func:`spectra_lines_figure` as a PNG (folders created, caption embedded)."""
    return save_png(spectra_lines_figure(spec, est_hz, paper_hz, **kwargs), path, dpi=110)
