"""The actuator-demand chart: peak torque per axis against segment duration, and torque lines.

Simulated peaks are open markers and the exact-tracking prediction a line drawn above them
(the two agree to a fraction of a percent, so a line drawn underneath would vanish); log
axes carry plain decimal tick labels at the grid's durations. Colours mean one thing per
panel: the spin in the first three, the torque axis in the fourth (u1 red, u2 green,
u3 blue, as in Fig. 2d), where the marker shape gives the segment duration.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullFormatter

from pdav.plots._common import save_png, set_caption

__all__ = ["demand_figure", "demand_chart"]

AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")
DURATION_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
_plain = FuncFormatter(lambda v, _pos: f"{v:g}")


def _log_axes(ax, durations: np.ndarray) -> None:
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(FixedLocator(durations))  # type: ignore[arg-type]  # stub: Sequence; arrays work
    ax.xaxis.set_major_formatter(_plain)
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 3.0, 5.0)))
    ax.yaxis.set_major_formatter(_plain)
    ax.yaxis.set_minor_formatter(NullFormatter())


def _slope(d: np.ndarray, y: np.ndarray) -> float:
    ok = np.isfinite(y) & (y > 0)
    return float(np.polyfit(np.log(d[ok]), np.log(y[ok]), 1)[0]) if ok.sum() >= 2 else float("nan")


def demand_figure(ds: xr.Dataset) -> Figure:
    """The figure of :func:`demand_chart`, with its caption attached."""
    fig = Figure(figsize=(17, 4.6))
    axes = fig.subplots(1, 4)
    d = ds.segment_duration.values
    spins = ds.spin.values
    sim = ds.peak_torque_components.values
    pred = ds.predicted_peak_torque_components.values
    spin_colours = [f"C{j}" for j in range(len(spins))]
    for k in range(3):
        ax = axes[k]
        for j in range(len(spins)):
            c = spin_colours[j]
            ax.plot(d, sim[:, j, k], "o", ms=8, mfc="none", mec=c, mew=1.5, zorder=2)
            ax.plot(d, pred[:, j, k], "--", color=c, lw=1.4, zorder=3)
        _log_axes(ax, d)
        ax.set_xlabel("segment duration (s)")
        ax.set_ylabel(f"peak |u{k + 1}| (N m)")
        ax.set_title(f"u{k + 1}: peak over every step", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        with np.errstate(divide="ignore", invalid="ignore"):
            spread = np.nanmax(np.nanmax(sim[:, :, k], axis=1) / np.nanmin(sim[:, :, k], axis=1) - 1.0)
        if len(spins) > 1 and np.isfinite(spread) and spread < 0.01:
            ax.text(0.97, 0.97, f"all {len(spins)} spins coincide\n(spread {100 * spread:.2g} %)",
                    transform=ax.transAxes, ha="right", va="top", fontsize=8,
                    bbox={"fc": "white", "ec": "0.7", "alpha": 0.9})  # fmt: skip
    handles = [
        Line2D([], [], color=c, lw=3, label=f"{s:g} rad/s") for c, s in zip(spin_colours, spins, strict=True)
    ]
    handles += [
        Line2D([], [], ls="none", marker="o", mfc="none", mec="0.3", mew=1.5, ms=8, label="simulated"),
        Line2D([], [], ls="--", color="0.3", lw=1.4, label="exact-tracking prediction"),
    ]
    axes[0].legend(handles=handles, fontsize=8, loc="lower left")
    ax = axes[3]
    for i in range(len(d)):
        mk = DURATION_MARKERS[i % len(DURATION_MARKERS)]
        for k in range(3):
            # u1 and u2 share their line: u1 drawn larger so both show
            ax.plot(spins, ds.line_hz.values[i, :, k], mk, ls="none", color=AXIS_COLOURS[k], mfc="none",
                    ms=11 if k == 0 else 6, mew=1.2)  # fmt: skip
    ws = np.linspace(spins.min(), spins.max(), 50)
    ax.plot(ws, ws / (2 * np.pi), "k--", lw=0.8, zorder=0)
    ax.plot(ws, ws / np.pi, "k:", lw=0.8, zorder=0)
    handles = [Line2D([], [], color=c, lw=3, label=f"u{k + 1}") for k, c in enumerate(AXIS_COLOURS)]
    handles += [
        Line2D([], [], ls="none", marker=DURATION_MARKERS[i % len(DURATION_MARKERS)], color="0.3", mfc="none",
               label=f"segments {dur:g} s")
        for i, dur in enumerate(d)
    ]  # fmt: skip
    handles += [
        Line2D([], [], ls="--", color="k", lw=0.8, label="spin/(2 pi)"),
        Line2D([], [], ls=":", color="k", lw=0.8, label="2 spin/(2 pi)"),
    ]
    ax.legend(handles=handles, fontsize=7, loc="upper left", ncol=2)
    ax.set_xlabel("spin omega_d (rad/s)")
    ax.set_ylabel("strongest torque line (Hz)")
    ax.set_title("frequency content (Hann, interpolated)", fontsize=9)
    ax.grid(True, alpha=0.3)
    fig.suptitle("Actuator demand over segment duration and spin", fontsize=10)
    fig.tight_layout()
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.nanmax(np.abs(sim - pred) / np.abs(pred))
    jmid = len(spins) // 2
    slopes = ", ".join(f"u{k + 1} {_slope(d, sim[:, jmid, k]):.2f}" for k in range(3))
    return set_caption(
        fig,
        f"Peak torque per axis falls with the segment duration T (log-log slopes at {spins[jmid]:g} rad/s: "
        f"{slopes}) and grows with the spin, the simulated peaks lying within {100 * rel:.2g} % of the "
        "exact-tracking prediction; the strongest lines sit at spin/(2 pi) for u1, u2 and at 2 spin/(2 pi) "
        "for u3.",
    )


def demand_chart(ds: xr.Dataset, path: str | Path) -> Path:
    """PNG (folders created, caption embedded): peak torque per axis against segment duration
    (one colour per spin, simulated open markers, prediction dashed) and the strongest line of
    each torque component against spin. Returns the path."""
    return save_png(demand_figure(ds), path, dpi=110)
