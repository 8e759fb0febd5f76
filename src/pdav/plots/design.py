"""``pdav design``'s figures: the worst-case decay rate over the gain plane, and against the
sample rate for the designed and the scenario's gains."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure

from pdav.analysis.robustness.design import GainDesign
from pdav.plots._common import save_png, set_caption

__all__ = ["plane_figure", "rate_figure", "write_design_figures"]


def _spec_text(d: GainDesign) -> str:
    s = d.spec
    hw = f"{d.sample_rate_hz:g} Hz, delay {d.delay_s:g} s"
    if d.bandwidth_hz is not None:
        hw += f", actuator lag {d.bandwidth_hz:g} Hz"
    spec = f"{s.gain_margin_db:g} dB, +{s.delay_margin_s:g} s, inertia +-{100 * s.inertia_uncertainty:g} %"
    return f"{hw}; spec {spec}"


def plane_figure(d: GainDesign) -> Figure:
    """``sigma`` (1/s) over ``(Lambda/eta, gamma)`` on log axes: the feasible region (sigma >
    0) outlined, the optimum and the scenario's gains marked."""
    a, g, s = d.plane
    fig = Figure(figsize=(8.5, 6.5), layout="constrained")
    ax = fig.subplots()
    finite = np.where(np.isfinite(s), s, np.nan)
    span = float(np.nanmax(np.abs(finite))) or 1.0
    lo, hi = float(np.nanmin(finite)), float(np.nanmax(finite))
    # the colour scale spans the feasible values and as much of the unstable side again, so
    # that the region that meets the spec does not fade against a large negative range
    vmin = max(lo, -2.0 * hi) if hi > 0 else lo
    norm = TwoSlopeNorm(vmin=min(vmin, -1e-9 * span), vcenter=0.0, vmax=max(hi, 1e-9 * span))
    mesh = ax.pcolormesh(a, g, finite, cmap="RdBu", norm=norm, shading="nearest")
    fig.colorbar(mesh, ax=ax, extend="min", label="worst-case decay rate sigma (1/s); > 0 meets the spec")
    if np.nanmax(finite) > 0 > np.nanmin(finite):
        ax.contour(a, g, finite, levels=[0.0], colors="k", linewidths=1.5)
    g0 = d.scenario.gains
    ax.plot(d.gains.Lambda / d.gains.eta, d.gains.gamma, "*", color="gold", mec="k", ms=18,
            label=f"designed: sigma = {d.decay_rate:.4g} 1/s")  # fmt: skip
    own = "fails the spec" if d.scenario_decay_rate is None else f"sigma = {d.scenario_decay_rate:.4g} 1/s"
    ax.plot(g0.Lambda / g0.eta, g0.gamma, "o", color="w", mec="k", ms=10, label=f"scenario's gains: {own}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("a = Lambda / eta (1/s)")
    ax.set_ylabel("gamma (1/s)")
    ax.set_title(f"Robust decay over the gain plane ({_spec_text(d)})", fontsize=9)
    ax.legend(loc="lower left", fontsize=8)
    share = float(np.mean(finite > 0))
    if d.feasible:
        text = (
            f"The spec is met in the outlined region ({share:.1%} of the plane shown); the designed gains "
            f"decay at {d.decay_rate:.4g} 1/s in the worst case ({d.worst_case['kind']} = "
            f"{d.worst_case['value']:.4g}), against the scenario's "
            + ("which fail it." if d.scenario_decay_rate is None else f"{d.scenario_decay_rate:.4g} 1/s.")
        )
    else:
        rate = d.min_feasible_sample_rate_hz
        need = f"a sample rate of {rate:.4g} Hz would" if rate is not None else f"any rate: {d.rate_answer}"
        text = (
            f"No gains meet the spec at {d.sample_rate_hz:g} Hz (the plane is red everywhere); the closest "
            f"are marked ({d.worst_case['kind']} binds); {need}."
        )
    set_caption(fig, text)
    return fig


def rate_figure(d: GainDesign) -> Figure:
    """``sigma`` against the sample rate (delay kept in seconds), designed vs scenario gains."""
    fs, sd, ss = d.rates
    fig = Figure(figsize=(8.5, 4.8), layout="constrained")
    ax = fig.subplots()
    ax.plot(fs, sd, "o-", color="C0", label="designed gains")
    ax.plot(fs, ss, "s--", color="C1", label="scenario's gains")
    ax.axhline(0.0, color="k", lw=1)
    ax.axvline(d.sample_rate_hz, color="0.5", ls=":", label=f"the scenario's rate, {d.sample_rate_hz:g} Hz")
    if d.min_feasible_sample_rate_hz is not None:
        fmin = d.min_feasible_sample_rate_hz
        ax.axvline(fmin, color="C2", ls="-.", label=f"lowest rate any gains meet the spec: {fmin:.4g} Hz")
    ax.set_xscale("log")
    ax.set_xlabel("sample rate (Hz)")
    ax.set_ylabel("worst-case decay rate sigma (1/s)")
    ax.set_title(f"Robust decay against the sample rate ({_spec_text(d)})", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ok = fs[sd > 0]
    set_caption(
        fig,
        "The designed gains meet the spec "
        + (f"from {ok.min():.4g} Hz on the rates shown" if ok.size else "at none of the rates shown")
        + " (they are designed for the scenario's rate; other rates would have other optima).",
    )
    return fig


def write_design_figures(d: GainDesign, folder: str | Path) -> list[Path]:
    """Both figures as PNGs in ``folder``: ``design_plane.png``, ``design_rates.png``."""
    folder = Path(folder)
    return [
        save_png(plane_figure(d), folder / "design_plane.png"),
        save_png(rate_figure(d), folder / "design_rates.png"),
    ]
