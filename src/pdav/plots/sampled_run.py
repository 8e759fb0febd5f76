"""One run of the sampled loop at a glance: pointing error, spin error, torque (matplotlib)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pdav.integrate.sampled_loop import SampledResult
from pdav.plots._common import save_png, set_caption

__all__ = ["sampled_run_figure", "write_sampled_run_figure"]


def sampled_run_figure(res: SampledResult) -> Figure:
    """Three panels over time: ``Psi%``, ``|e_omega3|`` and the torque on the body per
    axis (after delay and actuator) with the commands ``u_k`` behind it."""
    impl = res.scenario.sampled_implementation
    fig = Figure(figsize=(8, 7.5), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    psi_pct = 100.0 * res.Psi / 2.0
    ax1.plot(res.t, psi_pct, lw=1)
    ax1.set_ylabel("Psi% (%)")
    ax1.set_title(f"sampled loop: {impl.sample_rate:g} Hz, delay {impl.delay * 1e6:g} us")
    ax2.plot(res.t, np.abs(res.e_omega[:, 2]), lw=1)
    ax2.set_ylabel("|e_omega3| (rad/s)")
    tc = res.t[: res.u.shape[0]]
    for j, c in enumerate(("tab:blue", "tab:orange", "tab:green")):
        ax3.plot(tc, res.u[:, j], color=c, lw=0.6, alpha=0.35)
        ax3.step(tc, res.torque[:, j], where="post", color=c, lw=0.8, label=f"tau_{j + 1}")
    act = res.scenario.actuator
    if act is not None and act.torque_limit is not None:
        for lim in sorted(set(act.torque_limit)):
            ax3.axhline(lim, color="k", ls=":", lw=0.8)
            ax3.axhline(-lim, color="k", ls=":", lw=0.8)
    ax3.set_ylabel("torque (N m)")
    ax3.set_xlabel("t (s)")
    ax3.text(
        0.01,
        0.03,
        "transverse torques turn at the spin: they fill bands",
        transform=ax3.transAxes,
        fontsize=8,
    )
    ax3.legend(loc="upper right", fontsize=8)
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    state = "diverges" if res.diverged else "stays bounded"
    return set_caption(
        fig,
        f"The sampled loop at {impl.sample_rate:g} Hz ({res.steps_per_sample} RKMK4 steps a period) {state}: "
        f"max Psi% {np.nanmax(psi_pct):.3g} %, torque on the body (solid, after delay and actuator) "
        "beside the commands u_k (faint); dotted: the torque limits.",
    )


def write_sampled_run_figure(res: SampledResult, folder: str | Path) -> Path:
    """Write :func:`sampled_run_figure` as ``folder/sampled_run.png``."""
    return save_png(sampled_run_figure(res), Path(folder) / "sampled_run.png")
