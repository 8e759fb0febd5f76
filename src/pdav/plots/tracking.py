"""The paper's Fig. 2 panels for a tracking simulation (matplotlib, PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pdav.analysis.metrics import Spectrum  # noqa: E402
from pdav.integrate.simulate import SimulationResult  # noqa: E402

__all__ = ["fig2_panels"]


def _sphere(ax) -> None:
    u, v = np.mgrid[0 : 2 * np.pi : 40j, 0 : np.pi : 20j]
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v), color="0.85", linewidth=0.4)


def _pointing(res: SimulationResult, path: Path) -> None:
    fig = plt.figure(figsize=(6, 6))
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
    title = "Fig. 2a: pointing manoeuvre (body axes e1 red, e2 orange, e3 purple)"
    lim = (-1.2, 1.2)
    ax.set(xlim=lim, ylim=lim, zlim=lim, xlabel="E1", ylabel="E2", zlabel="E3", title=title)
    ax.set_box_aspect((1, 1, 1))
    ax.legend(loc="upper left", fontsize=8)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def _errors(res: SimulationResult, path: Path) -> None:
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a.plot(res.t, 100.0 * res.Psi / 2.0, lw=0.8)
    a.set(ylabel="Psi% (%)", title="Fig. 2b: percentage pointing error (top), spin error (bottom)")
    b.plot(res.t, res.e_omega[:, 2], lw=0.8, color="tab:red")
    b.set(xlabel="t (s)", ylabel="e_omega3 (rad/s)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def _rates(res: SimulationResult, spec: dict[str, Spectrum], path: Path) -> None:
    fig = plt.figure(figsize=(9, 7))
    gs = fig.add_gridspec(3, 2)
    rates = res.euler_rates
    a = fig.add_subplot(gs[0, :])
    b = fig.add_subplot(gs[1, :], sharex=a)
    for ax, name, col, label in (
        (a, "phi_dot", "k", "precession rate phi_dot (rad/s)"),
        (b, "theta_dot", "tab:blue", "nutation rate theta_dot (rad/s)"),
    ):
        if name in spec:
            t0, t1 = spec[name].window_s
            sel = (res.t >= t0) & (res.t <= t1)
            ax.plot(res.t[sel], rates[sel, 0 if name == "phi_dot" else 1], color=col, lw=0.6)
        ax.set(ylabel=label.split(" (")[0])
        ax.grid(alpha=0.3)
    a.set_title("Fig. 2c: Euler 3-1-3 precession and nutation rates and their spectra")
    b.set_xlabel("t (s)")
    for j, (name, col) in enumerate((("phi_dot", "k"), ("theta_dot", "tab:blue"))):
        ax = fig.add_subplot(gs[2, j])
        if name in spec:
            s = spec[name]
            ax.semilogy(s.freqs, np.maximum(s.amplitude, 1e-16), color=col, lw=0.6)
            ax.set_title(f"{name} spectrum (df = {s.resolution_hz:.3f} Hz)", fontsize=9)
        ax.set(xlabel="f (Hz)", ylabel="amplitude (rad/s)", xlim=(0, 800))
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def _torque(res: SimulationResult, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4))
    for i, c in enumerate(("tab:red", "tab:green", "tab:blue")):
        ax.plot(res.t, res.u[:, i], lw=0.5, color=c, label=f"u{i + 1}")
    ax.plot(res.t, np.linalg.norm(res.u, axis=1), lw=0.8, color="k", label="|u|")
    ax.set(xlabel="t (s)", ylabel="torque (N m)", title="Fig. 2d: control effort (body axes)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=4)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def fig2_panels(res: SimulationResult, spec: dict[str, Spectrum], out: Path) -> list[Path]:
    """Write the four Fig. 2 panels into the folder ``out``; returns their paths."""
    out = Path(out)
    paths = [out / n for n in ("fig2a_pointing.png", "fig2b_errors.png", "fig2c_rates.png",
                               "fig2d_torque.png")]  # fmt: skip
    _pointing(res, paths[0])
    _errors(res, paths[1])
    _rates(res, spec, paths[2])
    _torque(res, paths[3])
    return paths
