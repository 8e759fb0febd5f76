"""The sample rate a spinning PDAV vehicle needs: critical ZOH rate against the spin."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pdav.analysis.sampled.sampling import SamplingSweep
from pdav.plots._common import save_png, set_caption

__all__ = ["sampling_figure", "write_sampling_figure"]


def sampling_figure(sw: SamplingSweep) -> Figure:
    """Critical rate (exact map and python-control ZOH, frozen-model ZOH dashed) against
    omega_d, beside the spin frequency, the nutation estimate eq:freqest and the continuous
    exponents |lambda| / (2 pi); log-log, rates in Hz, spins in rad/s."""
    fig = Figure(figsize=(10.5, 5.0), layout="constrained")
    ax = fig.subplots()
    w = sw.spins
    ax.plot(w, sw.critical_hz, "o-", color="C0", lw=2, label="critical ZOH rate, exact one-sample map")
    ax.plot(w, sw.critical_zoh_hz, "x", color="k", ms=8, label="critical rate, python-control ZOH (check)")
    ok = np.isfinite(sw.critical_frozen_zoh_hz)
    if ok.any():
        ax.plot(
            w[ok],
            sw.critical_frozen_zoh_hz[ok],
            "+",
            color="C3",
            ms=9,
            label="ZOH of the frozen model (wrong)",
        )
    ax.plot(w, np.abs(w) / (2 * math.pi), ":", color="C2", label="spin omega_d / (2 pi)")
    ax.plot(w, sw.nutation_hz, "-.", color="C1", label="nutation estimate eq:freqest")
    lam_s, lam_g = sw.continuous_exponents
    for lam, name, ls in ((lam_s, "Lambda/eta", (0, (5, 2))), (lam_g, "gamma", (0, (1, 3)))):
        ax.axhline(abs(lam) / (2 * math.pi), color="0.5", ls=ls, lw=1, label=f"continuous |{name}| / (2 pi)")
    if sw.confirmed_below is not None:
        good = sw.confirmed_below & sw.confirmed_above & sw.has_boundary
        ax.plot(w[good], sw.critical_hz[good], "o", mfc="none", mec="C0", ms=13,
                label="confirmed by simulation (diverges at 0.8x, converges at 1.2x)")  # fmt: skip
        bad = ~good & sw.has_boundary
        if bad.any():
            ax.plot(w[bad], sw.critical_hz[bad], "s", color="r", ms=10, label="NOT confirmed by simulation")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("spin omega_d (rad/s)")
    ax.set_ylabel("rate (Hz)")
    extra = f", delay {sw.delay_s:g} s" if sw.delay_s else ""
    extra += f", actuator lag {sw.bandwidth_hz:g} Hz" if sw.bandwidth_hz else ""
    ax.set_title(f"Sample rate the sampled PDAV loop needs (zero-order hold{extra})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    b = sw.has_boundary
    if not b.any():
        return set_caption(
            fig,
            "No sample rate stabilizes this loop at any spin shown: it is unstable at every rate "
            "scanned (from 50 times its fastest rate, no higher than where the delay is 8 periods).",
        )
    k = int(np.argmax(np.where(b, sw.critical_hz, -np.inf)))
    conf = {
        True: "every boundary is confirmed",
        False: "NOT every boundary is confirmed",
        None: "unconfirmed",
    }
    agree = float(np.nanmax(np.abs(sw.critical_zoh_hz[b] / sw.critical_hz[b] - 1.0)))
    both = ok & b
    fro = sw.critical_frozen_zoh_hz[both] / sw.critical_hz[both] - 1.0
    frozen = f"the frozen model's ZOH is off by up to {np.max(np.abs(fro)):.0%}" if both.any() else ""
    if (~ok).any():
        frozen += (
            " and" if frozen else "the frozen model"
        ) + f" has no stable rate at {int((~ok).sum())} spin{'s' if int((~ok).sum()) > 1 else ''}"
    set_caption(
        fig,
        f"The loop needs at least {sw.critical_hz[b].min():.4g} Hz over the spins shown and "
        f"{sw.critical_hz[k]:.4g} Hz at omega_d = {w[k]:g} rad/s; the exact map and python-control's "
        f"ZOH agree {'to the last digit' if agree == 0.0 else f'to {agree:.1e}'}, {frozen}, and "
        f"{conf[sw.confirmed]} by simulation"
        + ("." if b.all() else f"; no rate stabilizes it at {int((~b).sum())} of the spins."),
    )
    return fig


def write_sampling_figure(sw: SamplingSweep, path: str | Path) -> Path:
    """:func:`sampling_figure` as a PNG at ``path``."""
    return save_png(sampling_figure(sw), path)
