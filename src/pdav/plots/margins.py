"""Figures of ``pdav margins``: Bode and Nyquist of each torque loop, the disk margin over
frequency, and the nonlinear runs that confirm every margin (matplotlib PNGs)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pdav.plots._common import save_png, set_caption

__all__ = ["bode_nyquist_figure", "checks_figure", "write_margin_figures"]

_COLORS = ("tab:blue", "tab:orange", "tab:green")


def bode_nyquist_figure(m) -> Figure:
    """Bode magnitude and phase of ``L_i(jw)`` (others closed), the Nyquist curves near
    ``-1`` with the disk of the multi-loop margin, and ``alpha(w)``."""
    fig = Figure(figsize=(15, 8.5), layout="constrained")
    ax_mag, ax_nyq = fig.add_subplot(2, 2, 1), fig.add_subplot(2, 2, 2)
    ax_ph, ax_disk = fig.add_subplot(2, 2, 3, sharex=ax_mag), fig.add_subplot(2, 2, 4)
    w = m.omega
    for i, c in enumerate(m.channels):
        L = m.loop_response[i]
        col = _COLORS[i]
        ax_mag.semilogx(w, 20 * np.log10(np.abs(L)), color=col, label=f"L_{c.channel}")
        ph = np.degrees(np.unwrap(np.angle(L)))
        # the branch that puts the crossover's phase in (-360, 0]: PM = 180 + phase there
        k = int(np.argmin(np.abs(w - c.crossover))) if math.isfinite(c.crossover) else 0
        ph = ph - 360.0 * math.ceil(ph[k] / 360.0)
        ax_ph.semilogx(w, ph, color=col)
        if math.isfinite(c.crossover):
            ax_mag.axvline(c.crossover, color=col, ls=":", lw=0.8)
            ax_ph.annotate(f"PM {c.phase_margin:.1f} deg", (c.crossover, ph[k]), color=col,
                           xytext=(8, -22 - 14 * i), textcoords="offset points",
                           arrowprops={"arrowstyle": "-", "color": col, "lw": 0.6})  # fmt: skip
        gm = c.gain_lower if c.gain_lower > 0 else None
        label = f"L_{c.channel}: PM {c.phase_margin:.1f} deg at {c.crossover:.0f} rad/s"
        if gm is not None:
            label += f", GM x{gm:.3g} ({20 * math.log10(gm):.1f} dB) at {c.gain_lower_frequency:.0f} rad/s"
        ax_nyq.plot(L.real, L.imag, color=col, label=label)
        ax_nyq.plot(L.real, -L.imag, color=col, ls="--", lw=0.7)
    ax_mag.axhline(0.0, color="k", lw=0.6)
    ax_mag.set_ylabel("|L_i| (dB)")
    ax_mag.set_title("Loop broken at one torque input, the other two closed")
    ax_mag.legend()
    ax_ph.axhline(-180.0, color="k", lw=0.6)
    ax_ph.set_ylabel("phase of L_i (deg)")
    ax_ph.set_xlabel("omega (rad/s)")
    th = np.linspace(0, 2 * np.pi, 400)
    ax_nyq.plot(np.cos(th), np.sin(th), color="0.7", lw=0.6)
    a = m.disk.alpha
    # the skew-0 disk in the L plane: L F with F in the disk; its critical region for one
    # loop is the disk with diameter [-g_hi^-1 ... -g_lo^-1] on the real axis
    lo, hi = -1.0 / m.disk.gain_lower, -1.0 / m.disk.gain_upper
    ax_nyq.add_patch(_circle(((lo + hi) / 2, 0.0), abs(hi - lo) / 2))
    ax_nyq.plot([-1], [0], "k+", ms=12)
    ax_nyq.set_xlim(-4, 4)
    ax_nyq.set_ylim(-3, 3)
    ax_nyq.set_aspect("equal")
    ax_nyq.set_xlabel("Re L_i")
    ax_nyq.set_ylabel("Im L_i")
    ax_nyq.set_title(f"Nyquist (dashed: negative frequencies); shaded: exclusion disk, alpha = {a:.4f}")
    ax_nyq.legend(fontsize=7, loc="lower right")
    ax_disk.semilogx(w, m.disk.alpha_of_omega, color="k")
    ax_disk.axhline(a, color="tab:red", ls="--", lw=0.8)
    ax_disk.set_xlabel("omega (rad/s)")
    ax_disk.set_ylabel("alpha(omega) = 1 / mu(S - I/2)")
    ax_disk.set_title(
        f"Multi-loop disk margin alpha = {a:.4f} (min over omega)\nall channels at once: gain in "
        f"[{m.disk.gain_lower:.3f}, {m.disk.gain_upper:.3f}] or phase within +-{m.disk.phase:.1f} deg"
    )
    worst = min(m.channels, key=lambda c: c.phase_margin)
    set_caption(
        fig,
        f"Loops at the plant input of the desired equilibrium (omega_d = {m.omega_d:g} rad/s): the smallest "
        f"phase margin is {worst.phase_margin:.1f} deg on {worst.channel} at {worst.crossover:.0f} rad/s, "
        f"and all three channels together tolerate gains in [{m.disk.gain_lower:.3f}, "
        f"{m.disk.gain_upper:.3f}] (disk margin {a:.4f}).",
    )
    return fig


def _circle(centre, radius):
    from matplotlib.patches import Circle

    return Circle(centre, radius, color="tab:red", alpha=0.15)


def checks_figure(m) -> Figure:
    """Distance from the equilibrium of every nonlinear run, inside (solid) and outside
    (dashed) its margin, beside the linear model's rate."""
    checks = m.checks
    names = list(dict.fromkeys(c.margin for c in checks))
    ncol = 4
    nrow = math.ceil(len(names) / ncol)
    fig = Figure(figsize=(4.2 * ncol, 3.2 * nrow), layout="constrained")
    n_ok = 0
    for k, name in enumerate(names):
        ax = fig.add_subplot(nrow, ncol, k + 1)
        for c in (c for c in checks if c.margin == name):
            ls = "-" if c.side == "inside" else "--"
            col = "tab:green" if c.stable else "tab:red"
            ax.semilogy(c.t * 1e3, c.distance, ls=ls, color=col,
                        label=f"{c.side}: {c.setting:.4g} {c.unit}, rate {c.measured_rate:+.1f} "
                              f"(lin. {c.linear_rate:+.1f}) /s")  # fmt: skip
            n_ok += c.confirmed
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("t (ms)")
        ax.set_ylabel("distance")
        ax.legend(fontsize=7)
    set_caption(
        fig,
        f"Nonlinear runs of pdav's plant and control law with the torque perturbed just inside (solid) and "
        f"just outside (dashed) each margin: {n_ok} of {len(checks)} behave as the margin says "
        f"(green converges, red diverges), at the rates the linear loop predicts.",
    )
    return fig


def write_margin_figures(m, folder: str | Path) -> list[Path]:
    """``margins.png`` (Bode, Nyquist, disk) and, with checks, ``margin_checks.png``."""
    folder = Path(folder)
    paths = [save_png(bode_nyquist_figure(m), folder / "margins.png")]
    if m.checks:
        paths.append(save_png(checks_figure(m), folder / "margin_checks.png"))
    return paths
